"""The models a fit can train, by ``cfg.model`` name: each entry a class with the Model constructors
(radiance.train.model). A new model is one more entry here; the trainer reaches models only through this."""

from __future__ import annotations

import numpy as np

from radiance.config import RunConfig
from radiance.errors import InputError
from radiance.train.grid_model import GridModel
from radiance.train.model import Model
from radiance.train.nerf_model import NerfModel
from radiance.train.scene import Scene

MODELS: dict[str, type] = {"grid": GridModel, "nerf": NerfModel}


def model_class(name: str) -> type:
    """The registered class of model ``name``; InputError naming the known ones otherwise."""
    if name not in MODELS:
        raise InputError(f"unknown model {name!r}; use one of {', '.join(MODELS)}")
    return MODELS[name]


def resolve_config(cfg: RunConfig, scene: Scene) -> RunConfig:
    """cfg with cfg.model's automatic settings replaced by numbers for this scene (the saved config)."""
    return model_class(cfg.model).resolve_config(cfg, scene)


def build_model(cfg: RunConfig, scene: Scene) -> Model:
    """A fresh model cfg.model names, over the scene."""
    return model_class(cfg.model).build(cfg, scene)


def model_from_geometry(cfg: RunConfig, geometry: dict[str, np.ndarray]) -> Model:
    """The model cfg.model names, placed as a checkpoint's geometry arrays say (no scene needed)."""
    return model_class(cfg.model).from_geometry(cfg, geometry)
