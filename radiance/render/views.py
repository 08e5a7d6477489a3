"""``radiance render``: a fitted run's held-out views (images, depth, errors, metrics) and its render-path
animation, into RUN/render/."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np

from radiance.images import depth_colors, error_image, srgb_to_linear, to_uint8, write_exr, write_png
from radiance.metrics import psnr, ssim
from radiance.render.paths import path_cameras, path_fps
from radiance.render.video import write_animation


def view_table(rows: list[dict]) -> str:
    """Markdown table of per-view PSNR/SSIM with a mean row."""
    lines = ["| view | source | PSNR (dB) | SSIM |", "|---|---|---|---|"]
    lines += [f"| {r['image']} | {r['source']} | {r['psnr']:.2f} | {r['ssim']:.4f} |" for r in rows]
    if rows:
        lines.append(f"| mean | | {np.mean([r['psnr'] for r in rows]):.2f} | {np.mean([r['ssim'] for r in rows]):.4f} |")
    return "\n".join(lines) + "\n"


def write_view(folder: Path, stem: str, rgb, depth, truth) -> dict:
    """Prediction PNG + linear EXR, depth EXR + coloured PNG and error PNG of one held-out view."""
    files = {"image": f"{stem}.png", "exr": f"{stem}.exr", "depth_exr": f"{stem}_depth.exr",
             "depth_png": f"{stem}_depth.png", "error": f"{stem}_error.png"}
    write_png(folder / files["image"], to_uint8(rgb))
    write_exr(folder / files["exr"], srgb_to_linear(rgb))
    write_exr(folder / files["depth_exr"], depth)
    write_png(folder / files["depth_png"], depth_colors(depth))
    write_png(folder / files["error"], error_image(rgb, truth))
    return files


def render_run(run_dir, epoch: int | None = None, orbit: bool = True, frames: int | None = None,
               progress: bool = True, path: str = "auto") -> Path:
    """Render a fitted run's held-out views (and orbit GIF on ``path``: see path_cameras) into RUN/render/;
    returns that folder.

    The checkpoint places the field and the render path (radiance.train.run), so the orbit renders with the
    dataset folder gone; the held-out views need its photos, and are skipped with a note when it is gone.
    Everything is written to a temporary folder first and moved into place at the end; the run folder is
    locked meanwhile (radiance.files.folder_lock).
    """
    from tqdm import tqdm

    from radiance.config import RunConfig
    from radiance.render.image import render_image
    from radiance.files import atomic_path, folder_lock
    from radiance.train.run import dataset_of, open_run

    run_dir = Path(run_dir)
    cfg = RunConfig.load(run_dir / "config.json")
    out, old = run_dir / "render", run_dir / ".render.old"
    with folder_lock(run_dir):
        dataset = dataset_of(cfg) if cfg.data and Path(cfg.data).is_dir() else None
        run = open_run(run_dir, epoch, cfg, dataset)
        field, background = run.model.field, run.background
        with atomic_path(out) as tmp:
            (tmp / "test").mkdir(parents=True)
            write_held_out(tmp / "test", run, progress)
            if orbit:
                n_frames = cfg.render.orbit_frames if frames is None else frames
                cams = path_cameras(run.scene, path, field.center, n_frames, cfg.render.orbit_res)
                images = [to_uint8(render_image(field, cam, background, cfg.render.chunk_rays)[0])
                          for cam in tqdm(cams, desc="orbit", disable=not progress)]
                write_animation(tmp / "orbit.gif", images, path_fps(path))
            shutil.rmtree(old, ignore_errors=True)
            if out.exists():
                out.rename(old)  # swap by renames: a failure never leaves a half-written render/
        shutil.rmtree(old, ignore_errors=True)
    return out


def write_held_out(folder: Path, run, progress: bool) -> None:
    """Each held-out view's files (write_view) and index.json, metrics.md and metrics.csv into ``folder``,
    for a radiance.train.run.RestoredRun; without its dataset, empty tables and a one-line note (logged)."""
    import logging

    from tqdm import tqdm

    from radiance.render.image import render_image

    rows, dataset, note = [], run.dataset, None
    if dataset is None:
        note = (f"held-out views skipped: their photos are in the dataset {run.cfg.data}, which is not there "
                "(move it back to score them)")
        logging.getLogger(__name__).warning(note)
    for i in tqdm([] if dataset is None else dataset.test, desc="held-out views", disable=not progress):
        rgb, depth, _ = render_image(run.model.field, dataset.cameras[i], run.background, run.cfg.render.chunk_rays)
        truth = dataset.images[i]
        files = write_view(folder, Path(dataset.names[i]).stem, rgb, depth, truth)
        rows.append({"source": dataset.names[i], **files, "psnr": psnr(rgb, truth), "ssim": ssim(rgb, truth)})
    index = {"epoch": run.epoch, "views": rows, **({"skipped": note} if note else {})}
    (folder / "index.json").write_text(json.dumps(index, indent=2))
    (folder / "metrics.md").write_text(view_table(rows))
    with open(folder / "metrics.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["image", "source", "psnr", "ssim"], extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
