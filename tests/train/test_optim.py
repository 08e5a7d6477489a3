"""The optimizer adapter: Dr.Jit's private Adam state layout pinned, moments round trip, learning rates."""

from __future__ import annotations

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from drjit.opt import Adam

from radiance.config import RunConfig
from radiance.field.cells import corners
from radiance.field.grid import MLP_KEY
from radiance.field.nerf import COARSE_KEY, FINE_KEY
from radiance.train.grid_model import resolution_schedule
from radiance.train.model import Steps
from radiance.train.optim import (Moments, SparseAdam, adam_moments, load_moments, make_optimizer, moment_arrays,
                                  set_adam_moments, set_learning_rates)
from radiance.train.registry import model_from_geometry

GRAD = np.array([0.5, -2.0, 4.0], dtype=np.float32)


def adam_step(opt: Adam, key: str = "x") -> None:
    """One Adam step with the gradient GRAD on parameter ``key`` (loss = sum(x * GRAD))."""
    x = opt[key]
    dr.backward(dr.sum(x * mi.Float(GRAD)))
    opt.step()


def test_adam_state_layout_is_the_one_the_adapter_reads():
    # Dr.Jit 1.5 keeps (value, promoted, lr, (t, m, v, v_max)); after one step from zero moments with
    # beta_1 = 0.9, beta_2 = 0.999: t = 1, m = 0.1 g, v = 0.001 g^2.
    opt = Adam(lr=0.1)
    opt["x"] = mi.Float(1.0, 2.0, 3.0)
    adam_step(opt)
    value, promoted, lr, extra = opt.state["x"]
    assert promoted is False and lr is None and len(extra) == 4 and extra[3] is None
    got = adam_moments(opt, "x")
    assert got.t == 1
    np.testing.assert_allclose(got.m, 0.1 * GRAD, rtol=1e-6)
    np.testing.assert_allclose(got.v, 0.001 * GRAD ** 2, rtol=1e-4)  # float32: 1 - 0.999 keeps 4 digits


def test_written_moments_drive_the_next_step():
    # From t = 4, m, v set by hand, Adam's next update is lr * m_hat / sqrt(v_hat) (epsilon 1e-8, tiny):
    # m' = 0.9 m + 0.1 g, v' = 0.999 v + 0.001 g^2, hats divided by 1 - beta^5.
    m0, v0 = np.array([0.2, 0.1, -0.3], np.float32), np.array([0.04, 0.5, 0.09], np.float32)
    opt = Adam(lr=0.1)
    opt["x"] = mi.Float(1.0, 2.0, 3.0)
    set_adam_moments(opt, "x", Moments(4, m0, v0))
    assert adam_moments(opt, "x").t == 4
    adam_step(opt)
    m1, v1 = 0.9 * m0 + 0.1 * GRAD, 0.999 * v0 + 0.001 * GRAD ** 2
    step = 0.1 * (m1 / (1 - 0.9 ** 5)) / np.sqrt(v1 / (1 - 0.999 ** 5))
    np.testing.assert_allclose(np.asarray(opt["x"]), np.array([1.0, 2.0, 3.0]) - step, rtol=1e-5)
    assert adam_moments(opt, "x").t == 5


def resumes_as_it_went_on(opt: Adam, copy: Adam, key: str, step) -> dict:
    """Load opt's checkpoint arrays into ``copy`` (which holds opt's values), step both: the same values
    after; a moment of the wrong size is refused by name. Returns the arrays."""
    arrays = moment_arrays(opt)
    load_moments(copy, arrays)
    step(opt)
    step(copy)
    np.testing.assert_array_equal(np.asarray(copy[key]), np.asarray(opt[key]))
    with pytest.raises(ValueError, match=f"opt.{key}.v"):
        load_moments(copy, {**arrays, f"opt.{key}.v": np.zeros(5, np.float32)})
    return arrays


def test_moments_round_trip_through_checkpoint_arrays():
    opt = Adam(lr=0.05)
    opt["x"] = mi.Float(1.0, 2.0, 3.0)
    for _ in range(3):
        adam_step(opt)
    copy = Adam(lr=0.05)
    copy["x"] = opt["x"]
    arrays = resumes_as_it_went_on(opt, copy, "x", adam_step)
    assert set(arrays) == {"opt.x.m", "opt.x.v", "opt.x.t"} and arrays["opt.x.t"].dtype == np.uint32


@pytest.mark.parametrize("channels", [3, 8])  # interleaved one channel at a time, and in packets of 4
def test_sparse_adam_moments_round_trip_through_checkpoint_arrays_as_views(channels):
    shape = (5, 6, 7)
    values = np.random.default_rng(0).normal(0, 1, (*shape, channels)).astype(np.float32)
    u = mi.Point3f(np.random.default_rng(3).uniform(0, 1, (3, 50)).astype(np.float32))

    def step(opt):
        lookup = opt.touched.lookup("g", opt["g"].array, channels, corners(u, shape))[0]
        dr.backward(dr.sum(dr.square(lookup - 2.0)))
        opt.step()

    opt = SparseAdam(lr=0.1, sparse=("g",))
    opt["g"] = mi.TensorXf(values)
    step(opt)
    step(opt)
    copy = SparseAdam(lr=0.1, sparse=("g",))
    copy["g"] = mi.TensorXf(np.asarray(opt["g"]))
    arrays = resumes_as_it_went_on(opt, copy, "g", step)
    assert arrays["opt.g.m"].size == arrays["opt.g.v"].size == values.size
    assert np.may_share_memory(arrays["opt.g.m"], arrays["opt.g.v"])  # views of the one array, not copies


def test_loaded_moments_are_copies_of_the_checkpoint_arrays():
    # Loaded moments live in Dr.Jit's own memory (fast packet lookups): changing the arrays they came from
    # afterwards changes nothing, and the steps never write into a checkpoint's arrays.
    m0, v0 = np.array([0.2, 0.1, -0.3], np.float32), np.array([0.04, 0.5, 0.09], np.float32)
    opt = Adam(lr=0.1)
    opt["x"] = mi.Float(1.0, 2.0, 3.0)
    set_adam_moments(opt, "x", Moments(4, m0, v0))
    m0[:] = 7.0
    adam_step(opt)
    np.testing.assert_allclose(adam_moments(opt, "x").m, 0.9 * np.array([0.2, 0.1, -0.3]) + 0.1 * GRAD, rtol=1e-6)
    assert m0.tolist() == [7.0, 7.0, 7.0]


def tiny_grid(outer_res: int = 0):
    cfg = RunConfig.tiny()
    geometry = {"box_min": np.full(3, -1.0), "box_max": np.ones(3), "outer_res": np.array(outer_res),
                "outer_near": np.array(0.5)}
    return model_from_geometry(cfg, geometry)


def test_learning_rates_decay_per_parameter_and_extras_take_ten_times_the_base():
    model = tiny_grid(outer_res=4)
    fc = model.cfg.fit
    defaults = RunConfig.default().fit  # two different rates (the tiny preset's box grids take 0.1 too)
    fc.lr_grid, fc.lr_background = defaults.lr_grid, defaults.lr_background
    assert fc.lr_grid != fc.lr_background
    opt = make_optimizer(model, model.field.initial_params(), "learned")
    set_learning_rates(opt, model, 0.5)
    scale = fc.lr_decay ** 0.5
    for key in ("density", "features"):
        assert opt.learning_rate(key) == pytest.approx(fc.lr_grid * scale)
    for key in ("outer_density", "outer_features"):  # the background's grids have their own rate
        assert opt.learning_rate(key) == pytest.approx(fc.lr_background * scale)
    assert opt.learning_rate(MLP_KEY) == pytest.approx(fc.lr_mlp * scale)
    assert opt.learning_rate("background") == pytest.approx(10 * fc.lr_mlp * scale)
    set_learning_rates(opt, model, 3.0)  # past the end: the final rate
    assert opt.learning_rate(MLP_KEY) == pytest.approx(fc.lr_mlp * fc.lr_decay)

    cfg = RunConfig.tiny("nerf")
    nerf = model_from_geometry(cfg, {"box_min": np.full(3, -1.0), "box_max": np.ones(3)})
    assert nerf.learning_rates(1.0) == {COARSE_KEY: pytest.approx(cfg.nerf.lr * cfg.fit.lr_decay),
                                        FINE_KEY: pytest.approx(cfg.nerf.lr * cfg.fit.lr_decay)}


def test_grid_grows_on_schedule_and_switches_entropy_on_late():
    cfg = RunConfig.tiny()
    cfg.field.grid_res, cfg.field.grid_res_start, cfg.fit.upsample_epochs = 64, 16, (1.0, 2.0)
    assert resolution_schedule(cfg, 10) == {10: 32, 20: 64}  # geometric: 16 -> 32 -> 64
    model = tiny_grid()
    model.cfg.fit.entropy_weight, model.cfg.fit.entropy_start = 0.01, 0.25
    opt = make_optimizer(model, model.field.initial_params(), (1.0, 1.0, 1.0))
    steps = Steps(per_epoch=4, total=8)
    model.before_step(opt, 1, steps)
    assert not model.field.entropy_on and model.field.res == 16
    model.before_step(opt, 8, steps)  # the tiny preset grows at epoch 2.0: step 8, to grid_res 32
    assert model.field.entropy_on and model.field.res == 32
    assert tuple(opt["density"].shape[:3]) == model.field.shape
    assert math.isclose(model.learning_rates(0.0)["density"], model.cfg.fit.lr_grid)
    model.cfg.fit.entropy_epochs = 0.5  # a long run: on after half an epoch, not a quarter of the run
    long_run = Steps(per_epoch=4, total=80)
    model.before_step(opt, 1, long_run)
    assert not model.field.entropy_on
    model.before_step(opt, 2, long_run)
    assert model.field.entropy_on
