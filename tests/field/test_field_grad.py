"""Finite-difference checks of the gradients of grid lookups and of compositing."""

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from radiance.config import FieldConfig
from radiance.field.grid import VoxelField
from radiance.field.volume import composite_weights


def small_field():
    cfg = FieldConfig(grid_res=8, grid_res_start=8, features=4, hidden=16)
    field = VoxelField(cfg, [-1, -1, -1], [1, 1, 1], seed=1)
    rng = np.random.default_rng(0)
    params = field.initial_params()
    params["density"] = mi.TensorXf(rng.normal(0, 2, (8, 8, 8, 1)).astype(np.float32))
    params["features"] = mi.TensorXf(rng.normal(0, 1, (8, 8, 8, 4)).astype(np.float32))
    return field, params


def density_sum(field, params, points):
    field.load(params)
    return dr.sum(field.sigma(points))


@pytest.mark.parametrize("voxel", [(3, 4, 2), (4, 4, 4)])
def test_density_lookup_gradient_matches_finite_differences(voxel):
    field, params = small_field()
    # Points within reach of the voxel's centre (z, y, x) -> (x, y, z), so float32 sums stay small.
    centre = -1 + (np.array(voxel[::-1]) + 0.5) * 0.25
    points = mi.Point3f((centre[:, None] + np.random.default_rng(1).uniform(-0.2, 0.2, (3, 16))).astype(np.float32))
    dens = params["density"]
    dr.enable_grad(dens)
    params["density"] = dens
    dr.backward(density_sum(field, params, points))
    analytic = np.asarray(dens.grad)[voxel][0]
    base = np.asarray(dr.detach(dens))
    eps = 5e-2
    values = []
    for sign in (1, -1):
        moved = base.copy()
        moved[voxel] += sign * eps
        values.append(float(density_sum(field, dict(params, density=mi.TensorXf(moved)), points)[0]))
    numeric = (values[0] - values[1]) / (2 * eps)
    assert analytic != 0
    assert analytic == pytest.approx(numeric, rel=2e-2)


def test_color_gradient_reaches_features():
    field, params = small_field()
    feats = params["features"]
    dr.enable_grad(feats)
    params["features"] = feats
    field.load(params)
    p = mi.Point3f(np.random.default_rng(2).uniform(-0.5, 0.5, (3, 32)).astype(np.float32))
    d = dr.normalize(mi.Array3f(1, 0.2, 0.1)) + mi.Array3f(dr.zeros(mi.Float, 32))
    dr.backward(dr.sum(dr.sum(field.color(p, d))))
    assert np.abs(np.asarray(feats.grad)).sum() > 0


def test_render_of_uniform_features_is_their_colour_times_opacity():
    # Deferred shading: each ray's decoder input is its weight-averaged feature vector; where every sample
    # has the same features that is those features, so a ray renders color() scaled by its opacity, over
    # the background, whatever its density (half-covered rays included).
    field, params = small_field()
    params["features"] = mi.TensorXf(np.tile(np.float32([0.8, -0.5, 0.3, 1.2]), (8, 8, 8, 1)))
    field.load(params)
    rng = np.random.default_rng(4)
    n = 64
    origins = mi.Array3f(*np.tile([[-3.0], [0.0], [0.0]], (1, n)).astype(np.float32))
    dirs = dr.normalize(mi.Array3f(1.0, *rng.uniform(-0.3, 0.3, (2, n)).astype(np.float32)))
    background = mi.Array3f(0.1, 0.2, 0.9)
    with dr.suspend_grad():
        out = field.render(origins, dirs, dr.full(mi.Float, 0.5, n), background)
        colour = np.asarray(field.color(mi.Point3f(0.0, 0.0, 0.0) + mi.Point3f(dr.zeros(mi.Float, n)), dirs))
    opacity = np.asarray(out.opacity)
    assert opacity.min() < 0.9 and opacity.max() > 0.1  # a spread of covers
    expected = opacity * colour + (1 - opacity) * np.array([[0.1], [0.2], [0.9]])
    assert np.asarray(out.rgb) == pytest.approx(expected, abs=2e-3)


def test_composite_weight_gradient_matches_finite_differences():
    ray = mi.UInt32([0, 0, 0, 1, 1])
    tau_np = np.array([0.3, 0.7, 0.2, 1.1, 0.4], dtype=np.float64)
    coeff = np.array([0.2, 0.9, 0.4, 0.6, 0.1])

    def value(t):
        return float(dr.sum(composite_weights(ray, mi.Float(t.astype(np.float32)), 2) * mi.Float(coeff))[0])

    tau = mi.Float(tau_np.astype(np.float32))
    dr.enable_grad(tau)
    dr.backward(dr.sum(composite_weights(ray, tau, 2) * mi.Float(coeff)))
    analytic = np.asarray(tau.grad)
    eps = 1e-3
    numeric = [(value(tau_np + eps * e) - value(tau_np - eps * e)) / (2 * eps) for e in np.eye(5)]
    assert analytic == pytest.approx(numeric, abs=2e-3)


def test_total_variation_of_a_single_spike():
    # One voxel raised by 1 in an 8^3 grid: 6 neighbouring pairs differ by 1, out of 3 * 8^3 terms.
    field, params = small_field()
    spike = np.zeros((8, 8, 8, 1), dtype=np.float32)
    spike[4, 4, 4] = 1.0
    params["density"] = mi.TensorXf(spike)
    assert float(field.tv_loss(params)[0]) == pytest.approx(6 / (3 * 8**3))
    params["density"] = mi.TensorXf(np.full((8, 8, 8, 1), 3.0, dtype=np.float32))
    assert float(field.tv_loss(params)[0]) == 0.0


def test_rays_stop_where_they_turn_opaque_and_render_and_learn_as_if_they_went_on(monkeypatch):
    # A wall fills the back of the box (x cells 3-7): behind its first cells a ray's transmittance is below
    # 1e-4, so the march drops those samples (EARLY_STOP_DEPTH); colour, opacity, depth and the density
    # gradient stay what the whole march gives.
    import radiance.field.grid as grid

    field, params = small_field()
    density = np.asarray(params["density"]).copy()
    density[:, :, 3:] = 12.0
    rng = np.random.default_rng(5)
    n = 64
    origins = mi.Array3f(*np.tile([[-3.0], [0.0], [0.0]], (1, n)).astype(np.float32))
    dirs = dr.normalize(mi.Array3f(1.0, *rng.uniform(-0.2, 0.2, (2, n)).astype(np.float32)))
    jitter = mi.Float(rng.random(n).astype(np.float32))

    def render():
        values = mi.TensorXf(density)
        dr.enable_grad(values)
        field.load(dict(params, density=values))
        out = field.render(origins, dirs, jitter, mi.Array3f(0.1, 0.2, 0.9))
        dr.backward(dr.sum(out.rgb.x + 2.0 * out.rgb.z + out.depth))
        return out, np.asarray(dr.grad(values))

    stopped, stopped_grad = render()
    with dr.suspend_grad():  # without gradients the first pass's optical depths are used as they are
        plain = field.render(origins, dirs, jitter, mi.Array3f(0.1, 0.2, 0.9))
    for a, b in ((plain.rgb, stopped.rgb), (plain.opacity, stopped.opacity), (plain.depth, stopped.depth)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-6)
    monkeypatch.setattr(grid, "EARLY_STOP_DEPTH", math.inf)
    whole, whole_grad = render()
    assert stopped.n_density < 0.7 * whole.n_density
    assert np.asarray(whole.opacity).min() > 0.9999
    for a, b, atol in ((stopped.rgb, whole.rgb, 2e-4), (stopped.opacity, whole.opacity, 2e-4),
                       (stopped.depth, whole.depth, 5e-4)):  # depth: the weight dropped, < 1e-4, times t < 5
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=atol)
    assert np.abs(whole_grad).max() > 0
    np.testing.assert_allclose(stopped_grad, whole_grad, atol=1e-3 * np.abs(whole_grad).max())
