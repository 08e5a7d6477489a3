"""The one door from the exporters (and the viewer, radiance.view) into a fitted run: its field, scene and
settings at one checkpoint, and the image files of the dataset it was fitted on.

Everything radiance.export and radiance.view need of radiance.train goes through ``load_fitted``, so a
change to how runs are restored is a change here only.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from radiance.config import RunConfig
from radiance.errors import InputError

if TYPE_CHECKING:
    import mitsuba as mi

    from radiance.field.protocol import Field
    from radiance.train.scene import Scene


@dataclass(frozen=True)
class Fitted:
    """A run at one checkpoint: its folder, epoch, config, scene (radiance.train.scene.Scene: cameras in
    OpenCV axes, world units; bbox; scene frame with ``up``), field (parameters loaded) and the colour
    behind it (sRGB Array3f, width 1: fixed or learned)."""

    run_dir: Path
    epoch: int
    cfg: RunConfig
    scene: Scene
    field: Field
    background: mi.Array3f


def load_fitted(run_dir: Path | str, epoch: int | None = None) -> Fitted:
    """The run in ``run_dir`` at checkpoint ``epoch`` (default: the newest); InputError (one line) when
    ``run_dir`` is no run folder or its checkpoint cannot be read."""
    run_dir = Path(run_dir)
    if not (run_dir / "config.json").is_file():
        what = "missing" if not run_dir.exists() else "not a run folder (no config.json)"
        raise InputError(f"{run_dir} is {what}: give the folder that `radiance fit --out` wrote")
    from radiance.train.run import open_run

    run = open_run(run_dir, epoch)
    return Fitted(run_dir, run.epoch, run.cfg, run.scene, run.model.field, run.background)


def image_plan(fitted: Fitted):
    """The dataset's files as the fit read them (radiance.data.plan.Plan: paths, names, cameras at those
    files' resolution, sparse points); InputError when the dataset folder is gone or unreadable."""
    from radiance.data.dataset import scan

    root = Path(fitted.cfg.data)
    if not root.is_dir():
        raise InputError(f"{root}, the dataset of run {fitted.run_dir}, is missing; camera files name its "
                         "images, so put it back (or export only --mesh / --mitsuba)")
    return scan(root, fitted.cfg.downscale)


def scene_up(fitted: Fitted):
    """(3,) unit world up of the run: its scene frame's, else the cameras' mean up (radiance.frame)."""
    from radiance.frame import mean_up

    frame = fitted.scene.frame
    return frame.up if frame is not None else mean_up(fitted.scene.cameras)


def object_box(fitted: Fitted):
    """((3,), (3,)) world [min, max] of the region the run modelled (its bbox, else the cameras' cube)."""
    from radiance.train.scene import scene_box

    return scene_box(fitted.scene)
