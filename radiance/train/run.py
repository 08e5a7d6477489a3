"""A fitted run folder, opened for rendering: its config, its dataset (when needed or there), and a model
restored from one of its checkpoints.

A checkpoint that holds its scene and geometry (radiance.train.checkpoint) restores without the dataset:
the box, the coordinate space and the render cameras are the fit's, not found again from the photos (so a
change to how a frame is chosen never moves an old run). Older checkpoints are placed by the dataset.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mitsuba as mi
from drjit.opt import Adam

from radiance.config import RunConfig
from radiance.data import Dataset, load_dataset
from radiance.errors import InputError
from radiance.train.checkpoint import load_checkpoint, restore, subset
from radiance.train.checkpoint_files import checkpoint_path, latest_epoch
from radiance.train.model import Model
from radiance.train.optim import background_color
from radiance.train.registry import build_model, model_from_geometry
from radiance.train.scene import Scene, resolve_background, scene_from_state, scene_of


@dataclass
class RestoredRun:
    """A run at one checkpoint: its config, epoch, scene, model (parameters loaded), optimizer, the
    background colour behind the field (Array3f, width 1) and the dataset when it was read (else None)."""

    cfg: RunConfig
    epoch: int
    scene: Scene
    model: Model
    opt: Adam
    background: mi.Array3f
    dataset: Dataset | None


def dataset_of(cfg: RunConfig) -> Dataset:
    """The dataset a run was fitted on, read as the fit read it; InputError when it is missing or bad."""
    return load_dataset(cfg.data, downscale=cfg.downscale, holdout_every=cfg.holdout_every,
                        center=cfg.frame.center, radius=cfg.frame.radius, up=cfg.frame.up, masks=cfg.masks)


def load_run(run_dir: Path) -> tuple[RunConfig, Dataset]:
    """A run's config and its dataset (as the fit saw it); InputError when either is missing or bad."""
    cfg = RunConfig.load(Path(run_dir) / "config.json")
    return cfg, dataset_of(cfg)


def has_scene(state: dict) -> bool:
    """Whether checkpoint arrays hold their scene and geometry (written since runs describe themselves)."""
    return "scene.world_from_cam" in state and "geometry.box_min" in state


def model_at(cfg: RunConfig, state: dict, dataset: Dataset | None) -> tuple[Scene, Model]:
    """(scene, untrained model) a checkpoint was fitted with: its own, or for an older checkpoint the
    dataset's (read from cfg.data when not given)."""
    if has_scene(state):
        return scene_from_state(subset(state, "scene.")), model_from_geometry(cfg, subset(state, "geometry."))
    scene = scene_of(dataset if dataset is not None else dataset_of(cfg))
    return scene, build_model(cfg, scene)


def open_run(run_dir: Path, epoch: int | None = None, cfg: RunConfig | None = None,
             dataset: Dataset | None = None) -> RestoredRun:
    """The run in run_dir at checkpoint ``epoch`` (default: the newest); cfg: its config (default: read
    from config.json). InputError (one line naming the file) for a missing, corrupt or mismatched one."""
    run_dir = Path(run_dir)
    cfg = RunConfig.load(run_dir / "config.json") if cfg is None else cfg
    epoch = latest_epoch(run_dir) if epoch is None else epoch
    if epoch <= 0:
        raise InputError(f"{run_dir}: no checkpoint in {run_dir / 'ckpt'}; run `radiance fit` first")
    path = checkpoint_path(run_dir, epoch)
    state = load_checkpoint(path)
    scene, model = model_at(cfg, state, dataset)
    background = resolve_background(cfg, scene)
    opt = restore(model, state, background, path)
    model.field.load(opt)
    return RestoredRun(cfg, epoch, scene, model, opt, background_color(opt, background), dataset)


def restore_run(run_dir: Path, cfg: RunConfig, dataset: Dataset | None, epoch: int):
    """(field, optimizer, background Array3f) of a run's checkpoint at ``epoch`` (see open_run)."""
    run = open_run(run_dir, epoch, cfg, dataset)
    return run.model.field, run.opt, run.background
