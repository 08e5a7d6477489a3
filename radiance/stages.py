"""The fit and render stages as typed calls, shared by ``radiance fit``, ``render``, ``run``, ``demo`` and
``compare`` (each command adds its own argument checks and output lines)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Callable

from radiance.config import RunConfig
from radiance.errors import InputError
from radiance.files import check_writable
from radiance.train.checkpoint_files import latest_epoch


def check_fit_target(cfg: RunConfig, run_dir: Path, resume: bool) -> None:
    """InputError, before anything is written, when ``run_dir`` cannot take this fit: not writable, or
    (resume) already past cfg.fit.epochs."""
    check_writable(run_dir, "run folder, or copy this one somewhere writable and resume the copy" if resume else
                   "--out")
    done = latest_epoch(run_dir)
    if resume and cfg.fit.epochs < done:
        raise InputError(f"{run_dir} already has {done} epochs; --epochs must be at least that")


def run_fit(cfg: RunConfig, run_dir: Path, resume: bool, progress: bool, announce: Callable[[str], None],
            on_step: Callable | None = None):
    """Load cfg.data, then fit it into ``run_dir`` (radiance.train.fit); returns the FitResult.

    announce: called with each line that describes the fit before it starts (the scene frame, how the masks
    were found, for the voxel grid where it samples, and the plan: radiance.schedule.plan_text); on_step:
    called after every training step (radiance.train.fit.FitRun.on_step).
    """
    from radiance import backend

    backend.use_variant(cfg.device)
    from radiance.data import load_dataset
    from radiance.frame import describe
    from radiance.schedule import fit_epochs, machine_gflops, plan_text
    from radiance.train.fit import fit
    from radiance.train.grid_model import outer_resolution, uses_ndc
    from radiance.train.scene import scene_of

    dataset = load_dataset(cfg.data, downscale=cfg.downscale, holdout_every=cfg.holdout_every,
                           center=cfg.frame.center, radius=cfg.frame.radius, up=cfg.frame.up, masks=cfg.masks,
                           progress=progress)
    announce(f"scene frame: {describe(dataset.frame)}")
    if dataset.mask_convention is not None:
        announce(f"masks: {dataset.mask_convention}")
    kind = cfg.model  # what the plan's expected rate is for (radiance.schedule.expected_rate)
    if cfg.model == "grid":
        scene = scene_of(dataset)
        background = not uses_ndc(cfg, scene) and outer_resolution(cfg, scene) > 0
        where = ("normalized device coordinates (linear in disparity, to infinity)" if uses_ndc(cfg, scene) else
                 "world box" + (" + background grid" if background else ""))
        announce(f"sampling: {where}")
        kind += "+background" if background else ""
    epochs = fit_epochs(cfg.fit.epochs, len(dataset.train) * dataset.width * dataset.height)  # as fit() resolves it
    announce(plan_text(len(dataset.train), len(dataset.names), dataset.width, dataset.height, epochs,
                       cfg.fit.budget_minutes, kind, machine_gflops(cfg.device)))
    return fit(dataset, cfg, Path(run_dir), resume=resume, progress=progress, on_step=on_step)


def clear_run(run_dir: Path, data: str, command: str) -> None:
    """Remove ``run_dir`` before a command fits it afresh: only when it is empty or a run of ``data`` (its
    config.json says so); InputError, deleting nothing, for a folder holding anything else."""
    run_dir = Path(run_dir)
    if not run_dir.exists():
        return
    try:
        ours = json.loads((run_dir / "config.json").read_text()).get("data") == str(Path(data).resolve())
    except (OSError, ValueError, AttributeError):
        ours = False
    if not ours and (not run_dir.is_dir() or any(run_dir.iterdir())):
        raise InputError(f"{run_dir} holds files `{command}` did not write (no run of {data}); move them away or "
                         "choose another --out")
    shutil.rmtree(run_dir)


def fit_summary(result, run_dir: Path) -> str:
    """The line that ends a fit: epochs and the last held-out PSNR."""
    last = result.metrics[-1] if result.metrics else None
    if last is None:
        return f"no epochs fitted; run in {run_dir}"
    return f"fitted {last.epoch} epochs: held-out PSNR {last.psnr:.2f} dB; run in {run_dir}"


def check_render_target(run_dir: Path) -> None:
    """InputError unless ``run_dir`` is a folder the renders can be written into."""
    if not run_dir.is_dir():
        what = "a file" if run_dir.exists() else "missing"
        raise InputError(f"{run_dir} is {what}: give the run folder that `radiance fit` wrote")
    check_writable(run_dir / "render", "run folder, or copy this one somewhere writable and render the copy")


def run_render(run_dir: Path, device: str, epoch: int | None = None, orbit: bool = True,
                 frames: int | None = None, path: str = "auto", progress: bool = True) -> tuple[Path, str]:
    """Render ``run_dir`` (radiance.render.views.render_run); returns (RUN/render, its mean-metrics line).

    path: a render path kind or a camera_path.json (radiance.render.paths), read before anything renders;
    frames: None for the path's own count (a camera_path.json's), else the run's."""
    from radiance import backend
    from radiance.render.paths import path_frames

    frames = path_frames(path, frames)  # a bad camera_path.json is refused here, before any rendering
    backend.use_variant(device)
    from radiance.render.views import render_run

    out = render_run(run_dir, epoch=epoch, orbit=orbit, frames=frames, progress=progress, path=path)
    table = (out / "test" / "metrics.md").read_text().strip().splitlines()
    return out, table[-1] if len(table) > 2 else "no held-out views"
