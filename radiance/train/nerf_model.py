"""NerfModel: the MLP NeRF baseline (MlpField) and how it is fitted: Adam at cfg.nerf.lr for both networks,
and the paper's loss, the coarse network's colour error added to the fine one's."""

from __future__ import annotations

import numpy as np

from radiance.config import RunConfig
from radiance.errors import InputError
from radiance.field.nerf import COARSE_KEY, FINE_KEY, MlpField
from radiance.train.model import Steps, decay_scale
from radiance.train.scene import Scene, scene_box


class NerfModel:
    """An MlpField over the scene's world box (the NeRF always samples the world box, never NDC)."""

    def __init__(self, cfg: RunConfig, field: MlpField):
        self.cfg = cfg
        self.field = field

    @staticmethod
    def resolve_config(cfg: RunConfig, scene: Scene) -> RunConfig:
        return cfg  # nothing automatic

    @classmethod
    def build(cls, cfg: RunConfig, scene: Scene) -> NerfModel:
        return cls.from_geometry(cfg, dict(zip(("box_min", "box_max"), scene_box(scene))))

    @classmethod
    def from_geometry(cls, cfg: RunConfig, geometry: dict[str, np.ndarray]) -> NerfModel:
        try:
            field = MlpField(cfg.nerf, geometry["box_min"], geometry["box_max"], seed=cfg.fit.seed)
        except ValueError as exc:
            raise InputError(f"bad NeRF settings: {exc}") from None
        return cls(cfg, field)

    def geometry(self) -> dict[str, np.ndarray]:
        """The world box's corners."""
        return {"box_min": self.field.box_min, "box_max": self.field.box_max}

    @property
    def base_lr(self) -> float:
        return self.cfg.nerf.lr

    def learning_rates(self, progress: float) -> dict[str, float]:
        scale = decay_scale(self.cfg.fit, progress)
        return {COARSE_KEY: self.base_lr * scale, FINE_KEY: self.base_lr * scale}

    def total_loss(self, loss, out, params, colour_error):
        """Plus the coarse network's colour error (the paper sums the two)."""
        return loss + colour_error(out.coarse_rgb)

    def before_step(self, opt, step: int, steps: Steps) -> None:
        pass

    def after_step(self, opt, step: int, steps: Steps) -> None:
        pass

    @property
    def grid_res(self) -> int:
        return 0

    @property
    def label(self) -> str:
        return "nerf"
