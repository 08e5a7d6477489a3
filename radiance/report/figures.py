"""The report's pictures: contact sheets (Pillow), camera positions and training curves (matplotlib).

Figures are built with ``matplotlib.figure.Figure`` (no pyplot: no global figure state, no GUI backend).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

THUMB = 112  # px: longest side of a contact-sheet thumbnail
LABEL_H = 16  # px below each thumbnail for its name
FAILED = (210, 30, 30)


def save(fig, path: Path) -> None:
    """Write a matplotlib Figure as PNG at 100 dpi."""
    fig.savefig(path, dpi=100, bbox_inches="tight")


def _sheet(thumbs: list[np.ndarray], names: list[str], failed: set[str], cols: int = 10) -> np.ndarray:
    """(H, W, 3) uint8 grid of (h, w, 3) uint8 thumbnails, each named below; failed ones framed red."""
    from PIL import Image, ImageDraw

    cols = max(1, min(cols, len(thumbs)))
    rows = -(-len(thumbs) // cols)
    cell_w, cell_h = THUMB + 8, THUMB + LABEL_H + 8
    sheet = Image.new("RGB", (cols * cell_w, rows * cell_h), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    for k, (thumb, name) in enumerate(zip(thumbs, names)):
        x0, y0 = (k % cols) * cell_w + 4, (k // cols) * cell_h + 4
        h, w = thumb.shape[:2]
        sheet.paste(Image.fromarray(thumb), (x0 + (THUMB - w) // 2, y0 + (THUMB - h) // 2))
        if name in failed:
            draw.rectangle((x0 - 3, y0 - 3, x0 + THUMB + 2, y0 + THUMB + 2), outline=FAILED, width=3)
        label = name if len(name) <= 18 else name[:8] + "…" + name[-9:]
        draw.text((x0, y0 + THUMB + 2), label.replace("…", "~"), fill=FAILED if name in failed else (60, 60, 60))
    return np.asarray(sheet)


def contact_sheet(paths: list[Path], failed: set[str]) -> np.ndarray:
    """Contact sheet of photo files (EXIF orientation applied), names below; ``failed`` names framed red."""
    from radiance.images import thumbnail

    return _sheet([thumbnail(p, THUMB) for p in paths], [p.name for p in paths], failed)


def contact_sheet_arrays(images: list[np.ndarray], names: list[str]) -> np.ndarray:
    """Contact sheet of (H, W, 3) uint8 images; names are shown below each."""
    from PIL import Image

    thumbs = []
    for img in images:
        im = Image.fromarray(img)
        scale = THUMB / max(im.size)
        im = im.resize((max(1, round(im.width * scale)), max(1, round(im.height * scale))),
                       Image.NEAREST if scale > 1 else Image.LANCZOS)
        thumbs.append(np.asarray(im))
    return _sheet(thumbs, [Path(n).name for n in names], set())


def view_frame(cameras, up=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e1, e2, up) unit (3,) axes for plotting: up as given (world vector) or the cameras' mean up vector
    (-y in OpenCV axes), e1 the main horizontal spread of the camera centres, e2 = up x e1."""
    up = -np.mean([c.world_from_cam[:3, 1] for c in cameras], axis=0) if up is None else np.asarray(up, float)
    up = up / np.linalg.norm(up) if np.linalg.norm(up) > 1e-6 else np.array([0.0, 0.0, 1.0])
    centres = np.stack([c.center for c in cameras])
    flat = centres - centres.mean(0)
    flat -= np.outer(flat @ up, up)
    seed = np.linalg.svd(flat, full_matrices=False)[2][0] if len(centres) > 1 and np.abs(flat).max() > 0 \
        else np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 = seed - (seed @ up) * up
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(up, e1), up


def camera_plot(cameras, test: np.ndarray, points: np.ndarray | None, up=None):
    """Figure: top-down (e1, e2) and side (e1, up) views of camera centres and viewing directions.

    cameras: Camera list (OpenCV axes, world units); test: (N,) bool, held-out views; points: (P, 3) world
    points (COLMAP's sparse model) or None; up: (3,) world up of the views, None for the cameras' mean.
    """
    from matplotlib.figure import Figure

    e1, e2, up = view_frame(cameras, up)
    centres = np.stack([c.center for c in cameras])
    forward = np.stack([c.world_from_cam[:3, 2] for c in cameras])
    span = float(np.ptp(centres, axis=0).max()) or 1.0
    fig = Figure(figsize=(10, 4.6))
    for ax, (a, b, names) in zip(fig.subplots(1, 2), [(e1, e2, ("horizontal 1", "horizontal 2")),
                                                      (e1, up, ("horizontal 1", "up"))]):
        xy = [np.stack([centres @ a, centres @ b], 1)]
        if points is not None and len(points):
            pts = points[np.random.default_rng(0).permutation(len(points))[:20000]]
            p = np.stack([pts @ a, pts @ b], 1)
            lo, hi = np.percentile(p, 5, axis=0), np.percentile(p, 95, axis=0)  # SfM's stray points stay off
            p = p[np.all((p >= lo) & (p <= hi), axis=1)]
            ax.scatter(p[:, 0], p[:, 1], s=3, c="0.45", alpha=0.6, linewidths=0, label="sparse points")
            xy.append(p)
        for mask, colour, label in [(~test, "tab:blue", "train"), (test, "tab:orange", "held out")]:
            if mask.any():
                ax.scatter(centres[mask] @ a, centres[mask] @ b, s=14, c=colour, label=label, zorder=3)
                tips = centres[mask] + 0.08 * span * forward[mask]
                for p, q in zip(centres[mask], tips):
                    ax.plot([p @ a, q @ a], [p @ b, q @ b], c=colour, lw=0.8, zorder=2)
        xy = np.concatenate(xy)
        lo, hi = xy.min(0), xy.max(0)
        pad = 0.08 * max(float((hi - lo).max()), 1e-9)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
        ax.grid(alpha=0.3)
    fig.axes[0].set_title("top-down")
    fig.axes[1].set_title("side")
    fig.axes[0].legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def training_plot(series: list[tuple[str, list[dict]]]):
    """Figure: held-out PSNR (dB) and training loss (log scale) against epoch, one line per run.

    series: (label, metrics.json records) pairs.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 3.8))
    ax_psnr, ax_loss = fig.subplots(1, 2)
    for label, records in series:
        epochs = [r["epoch"] - 1 + r.get("epoch_fraction", 1.0) for r in records]  # evaluations inside an epoch
        ax_psnr.plot(epochs, [r.get("psnr", np.nan) for r in records], marker="o", ms=3, label=label)
        ax_loss.plot(epochs, [r.get("loss", np.nan) for r in records], marker="o", ms=3, label=label)
    ax_psnr.set(xlabel="epoch", ylabel="held-out PSNR (dB)", title="held-out PSNR")
    ax_loss.set(xlabel="epoch", ylabel="training loss (MSE)", title="training loss", yscale="log")
    for ax in (ax_psnr, ax_loss):
        ax.grid(alpha=0.3)
        ax.xaxis.get_major_locator().set_params(integer=True)
    if len(series) > 1:
        ax_psnr.legend(fontsize=8)
    fig.tight_layout()
    return fig
