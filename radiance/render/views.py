"""Held-out renders, image metrics, depth colouring and the orbit GIF of a fitted run."""

from __future__ import annotations

import csv
import json
import os
import shutil
from pathlib import Path

import numpy as np
from skimage.metrics import structural_similarity


def psnr(pred: np.ndarray, truth: np.ndarray) -> float:
    """PSNR in dB of two (H, W, 3) images in [0, 1]."""
    mse = float(np.mean((np.asarray(pred, np.float64) - np.asarray(truth, np.float64)) ** 2))
    return float("inf") if mse == 0 else -10.0 * np.log10(mse)


def ssim(pred: np.ndarray, truth: np.ndarray) -> float:
    """SSIM of two (H, W, 3) images in [0, 1] (scikit-image, Gaussian window as in the NeRF papers)."""
    small = min(pred.shape[:2]) < 11
    return float(structural_similarity(pred, truth, channel_axis=2, data_range=1.0,
                                       gaussian_weights=not small, win_size=None if not small else 3))


def depth_colors(depth: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 colour-mapped depth (turbo, near = red... far = blue; 0 = no surface, black)."""
    from matplotlib import colormaps

    valid = depth > 0
    out = np.zeros((*depth.shape, 3), dtype=np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [1, 99])
        t = np.clip((depth - lo) / max(hi - lo, 1e-9), 0, 1)
        out[valid] = (colormaps["turbo_r"](t[valid])[:, :3] * 255).astype(np.uint8)
    return out


def error_image(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 heat map of the per-pixel absolute error (mean over channels, 0..0.25 -> full scale)."""
    from matplotlib import colormaps

    err = np.clip(np.abs(pred - truth).mean(axis=2) / 0.25, 0, 1)
    return (colormaps["inferno"](err)[..., :3] * 255).astype(np.uint8)


def to_uint8(rgb: np.ndarray) -> np.ndarray:
    """sRGB-encoded float image in [0, 1] -> uint8."""
    return np.round(np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def orbit_cameras(cameras, center, n_frames: int, size: int = 0) -> list:
    """Cameras on a circle around ``center`` at the input cameras' mean elevation and distance.

    "Up" is the mean of the cameras' up vectors (-y in OpenCV axes); intrinsics are the first camera's,
    resized to ``size`` pixels wide when size > 0. Returns n_frames Camera, looking at the centre.
    """
    from radiance.camera import Camera, orbit_poses

    center = np.asarray(center, dtype=np.float64)
    up = -np.mean([c.world_from_cam[:3, 1] for c in cameras], axis=0)
    up /= np.linalg.norm(up)
    offsets = np.stack([c.center for c in cameras]) - center
    dist = np.linalg.norm(offsets, axis=1)
    elevation = float(np.degrees(np.mean(np.arcsin(np.clip(offsets @ up / dist, -1, 1)))))
    first = cameras[0]
    scale = size / first.width if size > 0 else 1.0
    width, height = round(first.width * scale), round(first.height * scale)
    return [Camera(pose, first.fx * scale, first.fy * scale, width / 2, height / 2, width, height)
            for pose in orbit_poses(center, float(dist.mean()), elevation, n_frames, up=up)]


def path_cameras(dataset, path: str, center, n_frames: int, size: int = 0) -> list:
    """The GIF's n_frames Cameras: path 'orbit', 'spiral' or 'auto' (spiral for a forward-facing frame).

    A synth scene orbits ``center`` (the box centre) as orbit_cameras does; a real capture circles its photos'
    loop (frame.orbit_path). The spiral (frame.spiral_path) needs near/far bounds. size: width in pixels
    (0 = the photos'). InputError for a spiral without bounds.
    """
    from radiance import frame as scene
    from radiance.errors import InputError

    f = dataset.frame
    if path == "auto":
        path = "spiral" if f is not None and f.forward_facing else "orbit"
    if path == "spiral":
        if dataset.bounds is None:
            raise InputError(f"{dataset.root}: --path spiral needs near/far bounds (poses_bounds.npy or a COLMAP "
                             "model); use --path orbit")
        return scene.spiral_path(dataset.cameras, dataset.bounds, n_frames, size, up=None if f is None else f.up)
    if dataset.format != "synth" and f is not None:
        try:
            return scene.orbit_path(dataset.cameras, f, n_frames, size)
        except ValueError:  # centres on a line: no plane to circle in
            center = f.center
    return orbit_cameras(dataset.cameras, center, n_frames, size)


def write_gif(path, frames: list[np.ndarray], fps: int = 24) -> list[str]:
    """Write uint8 frames as a looping GIF, and an MP4 beside it when imageio's ffmpeg plugin is present.

    Returns the written file names.
    """
    import imageio.v3 as iio

    path = Path(path)
    iio.imwrite(path, np.stack(frames), extension=".gif", duration=1000 / fps, loop=0)
    written = [path.name]
    try:
        import imageio_ffmpeg  # noqa: F401  (optional: only its presence matters)
    except ImportError:
        return written
    iio.imwrite(path.with_suffix(".mp4"), np.stack(frames), fps=fps, codec="libx264", macro_block_size=1)
    return written + [path.with_suffix(".mp4").name]


def view_table(rows: list[dict]) -> str:
    """Markdown table of per-view PSNR/SSIM with a mean row."""
    lines = ["| view | source | PSNR (dB) | SSIM |", "|---|---|---|---|"]
    lines += [f"| {r['image']} | {r['source']} | {r['psnr']:.2f} | {r['ssim']:.4f} |" for r in rows]
    if rows:
        lines.append(f"| mean | | {np.mean([r['psnr'] for r in rows]):.2f} | {np.mean([r['ssim'] for r in rows]):.4f} |")
    return "\n".join(lines) + "\n"


def write_view(folder: Path, stem: str, rgb, depth, truth) -> dict:
    """Prediction PNG + linear EXR, depth EXR + coloured PNG and error PNG of one held-out view."""
    import imageio.v3 as iio

    from radiance.synth import write_exr
    from scenes.common import srgb_to_linear

    files = {"image": f"{stem}.png", "exr": f"{stem}.exr", "depth_exr": f"{stem}_depth.exr",
             "depth_png": f"{stem}_depth.png", "error": f"{stem}_error.png"}
    iio.imwrite(folder / files["image"], to_uint8(rgb))
    write_exr(folder / files["exr"], srgb_to_linear(rgb))
    write_exr(folder / files["depth_exr"], depth)
    iio.imwrite(folder / files["depth_png"], depth_colors(depth))
    iio.imwrite(folder / files["error"], error_image(rgb, truth))
    return files


def render_run(run_dir, epoch: int | None = None, orbit: bool = True, frames: int | None = None,
               progress: bool = True, path: str = "auto") -> Path:
    """Render a fitted run's held-out views (and orbit GIF on ``path``: see path_cameras) into RUN/render/;
    returns that folder.

    Everything is written to a temporary folder first and moved into place at the end.
    """
    from tqdm import tqdm

    from radiance.train import fit
    from radiance.field.volume import render_image

    run_dir = Path(run_dir)
    cfg, dataset = fit.load_run(run_dir)
    epoch = fit.latest_epoch(run_dir) if epoch is None else epoch
    field, opt, background = fit.restore_run(run_dir, cfg, dataset, epoch)
    out = run_dir / "render"
    tmp = run_dir / ".render.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "test").mkdir(parents=True)
    rows = []
    for i in tqdm(dataset.test, desc="held-out views", disable=not progress):
        rgb, depth, _ = render_image(field, dataset.cameras[i], background, cfg.render.chunk_rays)
        truth = dataset.images[i]
        stem = Path(dataset.names[i]).stem
        files = write_view(tmp / "test", stem, rgb, depth, truth)
        rows.append({"source": dataset.names[i], **files, "psnr": psnr(rgb, truth), "ssim": ssim(rgb, truth)})
    (tmp / "test" / "index.json").write_text(json.dumps({"epoch": epoch, "views": rows}, indent=2))
    (tmp / "test" / "metrics.md").write_text(view_table(rows))
    with open(tmp / "test" / "metrics.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["image", "source", "psnr", "ssim"], extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    if orbit:
        n_frames = cfg.render.orbit_frames if frames is None else frames
        cams = path_cameras(dataset, path, field.center, n_frames, cfg.render.orbit_res)
        images = [to_uint8(render_image(field, cam, background, cfg.render.chunk_rays)[0])
                  for cam in tqdm(cams, desc="orbit", disable=not progress)]
        write_gif(tmp / "orbit.gif", images)
    old = run_dir / ".render.old"
    shutil.rmtree(old, ignore_errors=True)
    if out.exists():
        out.rename(old)  # swap by renames: a failure never leaves a half-written render/
    os.replace(tmp, out)
    shutil.rmtree(old, ignore_errors=True)
    return out
