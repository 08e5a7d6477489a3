"""A third model plugs in through the registry alone: a one-colour field fits, checkpoints and renders with
the trainer, checkpoints and renderer unchanged."""

from __future__ import annotations

import drjit as dr
import imageio.v3 as iio
import mitsuba as mi
import numpy as np
import pytest

from radiance.config import RunConfig
from radiance.data import load_dataset
from radiance.field.volume import RayOutput, sigmoid
from radiance.render.views import render_run
from radiance.train import registry
from radiance.train.fit import fit
from radiance.train.model import decay_scale
from radiance.train.run import open_run
from radiance.train.scene import scene_box

pytestmark = pytest.mark.slow  # fits and renders

KEY = "flat.color"


class FlatField:
    """One learned colour on every ray, sigmoid of three logits (parameter KEY), fully opaque."""

    def __init__(self, center):
        self.center = np.asarray(center, np.float64)
        self.logits = dr.zeros(mi.Float, 3)

    def initial_params(self) -> dict:
        return {KEY: dr.zeros(mi.Float, 3)}

    def load(self, params) -> None:
        self.logits = params[KEY]

    def render(self, origins, dirs, jitter, background) -> RayOutput:
        n = dr.width(origins)
        colour = sigmoid(mi.Array3f(*(dr.gather(mi.Float, self.logits, i) for i in range(3))))
        return RayOutput(rgb=colour + mi.Array3f(dr.zeros(mi.Float, n)), opacity=dr.full(mi.Float, 1.0, n),
                         depth=dr.zeros(mi.Float, n), n_density=n, n_color=n)

    def state(self, params) -> dict[str, np.ndarray]:
        return {"logits": np.asarray(params[KEY])}

    def params_from_state(self, state: dict) -> dict:
        return {KEY: mi.Float(np.asarray(state["logits"], np.float32))}


class FlatModel:
    """The Model of a FlatField: one learning rate, no extra losses, no schedules."""

    LR = 0.2

    def __init__(self, cfg, field):
        self.cfg, self.field = cfg, field

    @staticmethod
    def resolve_config(cfg, scene):
        return cfg

    @classmethod
    def build(cls, cfg, scene):
        return cls.from_geometry(cfg, {"center": np.mean(scene_box(scene), axis=0)})

    @classmethod
    def from_geometry(cls, cfg, geometry):
        return cls(cfg, FlatField(geometry["center"]))

    def geometry(self):
        return {"center": self.field.center}

    base_lr = LR
    grid_res = 0
    label = "flat"

    def learning_rates(self, progress):
        return {KEY: self.LR * decay_scale(self.cfg.fit, progress)}

    def total_loss(self, loss, out, params, colour_error):
        return loss

    def before_step(self, opt, step, steps):
        pass

    def after_step(self, opt, step, steps):
        pass


def test_a_registered_model_fits_checkpoints_and_renders(data, tmp_path, monkeypatch):
    monkeypatch.setitem(registry.MODELS, "flat", FlatModel)
    cfg = RunConfig.tiny()
    cfg.data, cfg.model, cfg.fit.epochs = str(data), "flat", 3
    ds = load_dataset(data)
    out = tmp_path / "flat"
    result = fit(ds, cfg, out, progress=False)
    records = list(result.metrics)
    assert [r.epoch for r in records] == [1, 2, 3] and records[-1].loss < records[0].loss
    mean = ds.images[ds.train].reshape(-1, 3).mean(axis=0)  # the best single colour in the squared error
    run = open_run(out)  # placed by its own geometry
    learned = np.asarray(sigmoid(mi.Array3f(*(dr.gather(mi.Float, run.opt[KEY], i) for i in range(3))))).ravel()
    # from sigmoid(0) = 0.5 to within Adam's last steps (~lr / 10 in logits, batch means jitter) of the mean
    np.testing.assert_allclose(learned, mean, atol=0.06)
    assert np.allclose(run.model.field.center, np.mean(scene_box(ds), axis=0))
    folder = render_run(out, frames=2, progress=False)
    frame = np.asarray(iio.imread(folder / "orbit.gif", index=0), np.float64) / 255
    np.testing.assert_allclose(frame[..., :3].mean(axis=(0, 1)), learned, atol=0.01)  # that colour everywhere
