"""Model: what the trainer needs of a model besides its field, so that the trainer holds no model names.

A model is a Field (radiance.field.protocol) plus its training rules: the learning rate of each of its
parameters, the loss terms it adds to the colour error, and what it does before and after each step (a
voxel grid grows, refreshes its occupancy grid and switches its entropy term on). radiance.train.registry
maps each ``cfg.model`` name to a class with the constructors below; adding a model adds a class and a
registry entry, and touches neither the loop nor the checkpoints.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Protocol

import numpy as np

from radiance.config import FitConfig, RunConfig
from radiance.field.protocol import Field

if TYPE_CHECKING:
    import mitsuba as mi

    from radiance.field.volume import RayOutput
    from radiance.train.scene import Scene


@dataclass(frozen=True)
class Steps:
    """The step counts a fit's schedules refer to: per_epoch (batches in one pass over the training rays)
    and total (per_epoch x cfg.fit.epochs)."""

    per_epoch: int
    total: int


def decay_scale(fit: FitConfig, progress: float) -> float:
    """Learning-rate factor at ``progress`` (fraction of all steps): exponential decay from 1 to
    fit.lr_decay at progress 1, constant after."""
    return fit.lr_decay ** min(progress, 1.0)


class Model(Protocol):
    """A field and the rules for fitting it; ``cfg`` is the (resolved) run config it was built with. A
    model may also name ``sparse_keys``: parameters its field looks up through the optimizer's record of
    touched cells, updated only there (train.optim.SparseAdam); all others get Dr.Jit's dense Adam."""

    cfg: RunConfig
    field: Field

    @staticmethod
    def resolve_config(cfg: RunConfig, scene: Scene) -> RunConfig:
        """cfg with this model's automatic settings replaced by numbers for the scene (saved with the run)."""

    @classmethod
    def build(cls, cfg: RunConfig, scene: Scene) -> Model:
        """A fresh model over the scene (InputError for settings that cannot work)."""

    @classmethod
    def from_geometry(cls, cfg: RunConfig, geometry: dict[str, np.ndarray]) -> Model:
        """The model that ``geometry()`` described, without the scene (KeyError for a missing array)."""

    def geometry(self) -> dict[str, np.ndarray]:
        """Plain arrays that place the field (its box, coordinate space...), saved in each checkpoint."""

    @property
    def base_lr(self) -> float:
        """The model's base learning rate; the trainer's own parameters (background, exposure) take 10x."""

    def learning_rates(self, progress: float) -> dict[str, float]:
        """Learning rate of each of the field's parameters at ``progress`` (fraction of all steps)."""

    def total_loss(self, loss: mi.Float, out: RayOutput, params,
                   colour_error: Callable[[mi.Array3f], mi.Float]) -> mi.Float:
        """``loss`` (the batch's colour error) plus the model's own terms, in the order they are added;
        params: the optimizer; colour_error(rgb): the exposure-corrected colour error of another (n_rays,)
        colour against the batch's targets."""

    def before_step(self, opt, step: int, steps: Steps) -> None:
        """Called before step ``step`` (0-based) renders; may replace parameters in ``opt``."""

    def after_step(self, opt, step: int, steps: Steps) -> None:
        """Called after the optimizer's update; ``step`` counts the steps done."""

    @property
    def grid_res(self) -> int:
        """Cells along the longest axis of the model's grid for the metrics (0: no grid)."""

    @property
    def label(self) -> str:
        """A few words for the epoch line ("grid 64", "nerf")."""
