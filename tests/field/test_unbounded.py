"""Background region: merged box + disparity marching, and the contraction of space outside the box."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from radiance.config import FieldConfig
from radiance.field.cells import corners
from radiance.field.grid import VoxelField
from radiance.field.volume import march_unbounded


def everywhere(p):
    return dr.full(mi.Bool, True, dr.width(p))


def test_unbounded_march_is_front_to_back_and_puts_background_behind_the_box_from_its_exit():
    rng = np.random.default_rng(0)
    n, n_outer, t_near = 300, 16, 0.2
    o = rng.normal(size=(n, 3)) * 3
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    jitter = rng.random(n).astype(np.float32)
    s = march_unbounded(mi.Array3f(o.T.astype(np.float32)), mi.Array3f(d.T.astype(np.float32)), [-1, -1, -1],
                        [1, 1, 1], 0.1, 40, n_outer, t_near, mi.Float(jitter), everywhere, everywhere)
    ray, t, outer, spacing = np.asarray(s.ray), np.asarray(s.t), np.asarray(s.outer), np.asarray(s.spacing)
    assert np.all(np.diff(ray) >= 0)
    crossing, off_by_one = 0, 0
    for r in range(n):
        tt, oo, du = t[ray == r], outer[ray == r], spacing[ray == r]
        assert np.all(np.diff(tt) > 0)  # sorted
        p = o[r] + tt[:, None] * d[r]
        assert np.all(np.abs(p[~oo]) <= 1 + 1e-4)  # box samples lie in the box ...
        assert not np.any(np.all(np.abs(p[oo]) < 1 - 1e-3, axis=1))  # ... outer ones outside it
        assert len(oo[oo]) == n_outer and np.all(du[~oo] == 0)  # every outer sample kept, one step per ray
        disparity = 1.0 / tt[oo]
        assert np.allclose(np.diff(disparity)[:-1], -du[oo][0], rtol=1e-3)  # evenly spaced in disparity ...
        with np.errstate(divide="ignore"):
            ends = (np.array([[-1.0], [1.0]]) - o[r]) / d[r]
        t_in, t_out = max(np.minimum(*ends).max(), 0.0), np.maximum(*ends).min()
        if t_in >= t_out:  # ... from t_near when the ray misses the box
            assert tt.min() >= t_near * 0.999 and disparity.max() > 1.0 / t_near - du[0]
        else:  # through the box: free space in front of it, background only behind it, from its exit
            assert tt[oo].min() > t_out * 0.999 and disparity.max() > 1.0 / t_out - du[oo][0]
            crossing += (~oo).any()
            # every step of the chord is a box sample (float32 rounding may move one at its ends)
            chord = np.count_nonzero(t_in + (np.arange(40) + jitter[r]) * 0.1 < t_out)
            assert abs((~oo).sum() - chord) <= 1
            off_by_one += (~oo).sum() != chord
    assert crossing > 10 and off_by_one <= 3


def test_contraction_keeps_the_box_and_squeezes_infinity_into_the_shell():
    field = VoxelField(FieldConfig(grid_res=8, grid_res_start=8, features=3, hidden=8, outer_res=8), [0, 0, 0], [2, 4, 2])
    pts = np.array([[1, 2, 1], [2, 4, 2], [0, 0, 0], [1, 2 + 2 * 3.0, 1], [1e6, 2, 1], [-1e6, -1e6, 1]], dtype=np.float32)
    u = np.asarray(field.outer_unit(mi.Point3f(pts.T))).T
    np.testing.assert_allclose(u[0], [0.5, 0.5, 0.5], atol=1e-6)  # the box centre
    np.testing.assert_allclose(u[1], [0.75, 0.75, 0.75], atol=1e-6)  # a box corner: the inner cube's corner
    np.testing.assert_allclose(u[2], [0.25, 0.25, 0.25], atol=1e-6)
    np.testing.assert_allclose(u[3], [0.5, (2 - 1 / 3) / 4 + 0.5, 0.5], atol=1e-6)  # 3 half-extents up
    assert u[4][0] > 0.999 and u[5][0] < 0.001 and abs(u[5][1] - 0.25) < 1e-3  # far away: at the shell's edge


def test_last_background_sample_stays_finite_for_any_jitter():
    n = 64
    o = np.tile([[0.0, 0.0, 5.0]], (n, 1)).astype(np.float32)
    d = np.tile([[0.0, 0.6, 0.8]], (n, 1)).astype(np.float32)  # misses the box: every slot is background
    jitter = mi.Float(np.float32(1 - 2 ** -24) * np.ones(n, np.float32))  # (k + j) du rounds to 1 / t_near
    s = march_unbounded(mi.Array3f(o.T), mi.Array3f(d.T), [-1, -1, -1], [1, 1, 1], 0.1, 40, 64, 2.5, jitter,
                        everywhere, everywhere)
    field = VoxelField(FieldConfig(grid_res=8, grid_res_start=8, features=3, hidden=8, outer_res=8), [-1] * 3, [1] * 3)
    p = mi.Point3f(o[0]) + mi.Point3f(d[0]) * s.t
    assert np.all(np.isfinite(np.asarray(s.t))) and np.all(np.isfinite(np.asarray(field.outer_unit(p))))


def test_distortion_with_a_background_grid_uses_normalised_disparity():
    # one ray, half its weight on a box sample at t = 3 and half on a background sample at t = 1000:
    # in s = 1 - t_near / t the two are 0.33 apart (t / diag would put them ~290 box diagonals apart)
    from radiance.field.volume import Samples

    cfg = FieldConfig(grid_res=8, grid_res_start=8, features=3, hidden=8, outer_res=8, outer_samples=32)
    field = VoxelField(cfg, [0, 0, 0], [2, 2, 2], outer_near=1.0)
    s = Samples(ray=mi.UInt32([0, 0]), t=mi.Float([3.0, 1000.0]), outer=mi.Bool([False, True]),
                spacing=mi.Float([0.0, 1 / 32]))  # disparity step 1 / 32 per unit: 1 / 32 of s
    got = float(field._distortion(s, mi.Float([0.5, 0.5]), 0.1, float(np.sqrt(12)), 1)[0])
    s_box, s_far = 1 - 1 / 3.0, 1 - 1 / 1000.0
    expected = 2 * 0.25 * (s_far - s_box) + 0.25 * (0.1 / 9.0 + 1 / 32) / 3
    assert abs(got - expected) < 1e-5 * expected
    field.outer = False  # the box alone keeps t / diag
    box_only = float(field._distortion(s, mi.Float([0.5, 0.5]), 0.1, float(np.sqrt(12)), 1)[0])
    assert box_only > 100


def test_a_background_is_as_opaque_to_sparse_samples_as_to_dense_ones():
    # a uniform outer density, seen by the same rays with 16 and 128 outer samples per ray, and by rays
    # through the box (background samples from its exit) and beside it (from outer_near)
    rng = np.random.default_rng(3)
    o = np.tile([[0.0, 0.0, 4.0]], (200, 1))
    d = np.tile([[0.0, 0.0, -1.0]], (200, 1)) + rng.normal(scale=0.4, size=(200, 3)) * [1, 1, 0]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rays = mi.Array3f(o.T.astype(np.float32)), mi.Array3f(d.T.astype(np.float32))
    opacity = []
    for n_outer in (16, 128):
        cfg = FieldConfig(grid_res=8, grid_res_start=8, features=3, hidden=8, outer_res=8, outer_samples=n_outer)
        field = VoxelField(cfg, [-1] * 3, [1] * 3, outer_near=0.5)
        params = field.initial_params()
        params["density"] = dr.full(mi.TensorXf, -30.0, params["density"].shape)  # an empty box
        raw = np.log(np.expm1(0.05)) - field.outer_shift  # optical depth 0.05 per outer cell
        params["outer_density"] = dr.full(mi.TensorXf, raw, params["outer_density"].shape)
        field.load(params)
        with dr.suspend_grad():
            opacity.append(np.asarray(field.render(*rays, dr.full(mi.Float, 0.5, 200), mi.Array3f(0.0)).opacity))
    sparse, dense = opacity
    assert 0.2 < sparse.mean() < 0.9  # a haze, neither clear nor opaque
    assert np.abs(sparse - dense).max() < 0.05  # the same background, whatever the sampling


def test_entropy_is_that_of_the_box_alone_and_pushes_a_haze_towards_clear():
    # a faint uniform haze in the box (its background grid holds the same density): the entropy term sees
    # the box's opacity only, as the box renders it with its background switched off
    cfg = FieldConfig(grid_res=8, grid_res_start=8, features=3, hidden=8, outer_res=8, alpha_init=0.02)
    field = VoxelField(cfg, [-1] * 3, [1] * 3, outer_near=0.5)
    params = {k: mi.TensorXf(np.asarray(v)) if isinstance(v, mi.TensorXf) else v
              for k, v in field.initial_params().items()}  # copies: not the textures' own tensors
    dr.enable_grad(params["density"])
    field.load(params)
    rng = np.random.default_rng(1)
    o = np.tile([[0.0, 0.0, 4.0]], (64, 1)) + rng.normal(scale=0.3, size=(64, 3)) * [1, 1, 0]
    d = np.tile([[0.0, 0.0, -1.0]], (64, 1)) + rng.normal(scale=0.05, size=(64, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rays = mi.Array3f(o.T.astype(np.float32)), mi.Array3f(d.T.astype(np.float32))
    jitter, black = dr.full(mi.Float, 0.5, 64), mi.Array3f(0.0)
    assert field.render(*rays, jitter, black).entropy is None  # off until the fit switches it on
    field.entropy_on = True
    out = field.render(*rays, jitter, black)
    field.outer = False
    with dr.suspend_grad():
        a = np.asarray(field.render(*rays, jitter, black).opacity)
    assert 0.05 < a.min() and a.max() < 0.5  # a haze, neither clear nor opaque
    expected = np.mean(-(a * np.log(a) + (1 - a) * np.log(1 - a)))
    assert abs(float(out.entropy[0]) - expected) < 1e-4 * expected
    box_alone = field.render(*rays, jitter, black).entropy  # --entropy W without a background grid
    assert abs(float(box_alone[0]) - expected) < 1e-4 * expected
    dr.backward(out.entropy)
    grad = np.asarray(dr.grad(params["density"]))
    assert grad.sum() > 0 and grad.min() >= 0  # descending it lowers the box's density: towards clear


def test_each_grid_is_looked_up_at_its_own_points_only_with_the_same_values_and_gradients():
    # the merged lookups (field.grid.by_region) against both grids at every point, selected per point
    cfg = FieldConfig(grid_res=8, grid_res_start=8, features=3, hidden=8, outer_res=6)
    field = VoxelField(cfg, [-1] * 3, [1] * 3, outer_near=0.5)
    rng = np.random.default_rng(2)
    params = {k: mi.TensorXf(rng.normal(size=v.shape).astype(np.float32)) if isinstance(v, mi.TensorXf) else v
              for k, v in field.initial_params().items()}
    for key in ("density", "features", "outer_density", "outer_features"):
        dr.enable_grad(params[key])
    field.load(params)
    pts = rng.uniform(-3, 3, size=(200, 3)).astype(np.float32)
    p = mi.Point3f(pts.T)
    outer = mi.Bool(np.abs(pts).max(axis=1) > 1)
    weights = rng.normal(size=(3, 200)).astype(np.float32)

    def loss_and_grads(features):
        loss = sum(dr.sum(f * mi.Float(w)) for f, w in zip(features, weights))
        dr.backward(loss)
        grads = {k: np.asarray(dr.grad(params[k])).copy() for k in ("features", "outer_features")}
        for k in grads:
            dr.clear_grad(params[k])
        return [np.asarray(f) for f in features], grads

    merged, merged_grads = loss_and_grads(field.features(p, outer))
    inner = field.features(p)
    far = field._lookup("outer_features", corners(field.outer_unit(p), field.outer_occupancy.shape))
    both, both_grads = loss_and_grads([dr.select(outer, b, a) for a, b in zip(inner, far)])
    assert 60 < int(np.asarray(outer).sum()) < 190  # both kinds of points
    for a, b in zip(merged, both):
        assert np.allclose(a, b, atol=1e-6)
    for k in merged_grads:
        assert np.abs(merged_grads[k]).sum() > 0 and np.allclose(merged_grads[k], both_grads[k], atol=1e-6)


def test_a_background_grid_sampled_the_earlier_way_is_refused_with_the_fix():
    from radiance.errors import InputError

    cfg = FieldConfig(grid_res=8, grid_res_start=8, features=3, hidden=8, outer_res=4)
    field = VoxelField(cfg, [-1] * 3, [1] * 3, outer_near=0.5)
    state = field.state(field.initial_params())
    field.params_from_state(state)  # today's checkpoints load
    del state["outer_sampling"]  # as written before the background grid was sampled from the box's exit
    with pytest.raises(InputError, match="fit the run again"):
        field.params_from_state(state)


def test_the_detail_grid_adds_to_the_background_colour_features_only_and_is_checkpointed():
    from radiance.errors import InputError
    from radiance.field.cells import hashed_corners
    from radiance.field.grid import DETAIL_CHANNELS

    cfg = FieldConfig(grid_res=8, grid_res_start=8, features=6, hidden=8, outer_res=4, outer_detail=16)
    field = VoxelField(cfg, [-1] * 3, [1] * 3, outer_near=0.5)
    rng = np.random.default_rng(3)
    params = {k: mi.TensorXf(rng.normal(size=v.shape).astype(np.float32)) if isinstance(v, mi.TensorXf) else v
              for k, v in field.initial_params().items()}
    assert params["outer_detail"].shape == (16 ** 3, DETAIL_CHANNELS)
    dr.enable_grad(params["outer_detail"])
    field.load(params)
    pts = rng.uniform(-3, 3, size=(300, 3)).astype(np.float32)
    p = mi.Point3f(pts.T)
    outer = mi.Bool(np.abs(pts).max(axis=1) > 1)
    got = field.features(p, outer)
    u = field.outer_unit(p)
    coarse = field._lookup("outer_features", corners(u, field.outer_occupancy.shape))
    detail = field._lookup("outer_detail", hashed_corners(u, 16, 16 ** 3))
    inner = field._lookup("features", corners(field.unit(p), field.shape))
    far = np.asarray(outer)
    for c in range(cfg.features):
        want_far = np.asarray(coarse[c]) + (np.asarray(detail[c]) if c < DETAIL_CHANNELS else 0.0)
        want = np.where(far, want_far, np.asarray(inner[c]))
        assert np.allclose(np.asarray(got[c]), want, atol=1e-5)
    dr.backward(sum(dr.sum(f) for f in field.features(p, outer)))
    grad = np.asarray(dr.grad(params["outer_detail"])).reshape(-1, DETAIL_CHANNELS)
    assert grad.sum() == pytest.approx(DETAIL_CHANNELS * far.sum(), rel=1e-4)  # trilinear weights sum to 1

    state = field.state(params)
    assert np.array_equal(np.asarray(field.params_from_state(state)["outer_detail"]), state["outer_detail"])
    del state["outer_detail"]  # a run fitted without one, resumed with one
    with pytest.raises(InputError, match="--outer-detail"):
        field.params_from_state(state)


def test_only_the_background_points_marked_fine_add_the_detail_grid_and_get_its_gradient():
    """render() marks its heavier background samples (weight > DETAIL_WEIGHT): the rest take the coarse
    features alone and send the detail grid no gradient."""
    from radiance.field.cells import hashed_corners
    from radiance.field.grid import DETAIL_CHANNELS

    cfg = FieldConfig(grid_res=8, grid_res_start=8, features=6, hidden=8, outer_res=4, outer_detail=16)
    field = VoxelField(cfg, [-1] * 3, [1] * 3, outer_near=0.5)
    rng = np.random.default_rng(4)
    params = {k: mi.TensorXf(rng.normal(size=v.shape).astype(np.float32)) if isinstance(v, mi.TensorXf) else v
              for k, v in field.initial_params().items()}
    dr.enable_grad(params["outer_detail"])
    field.load(params)
    pts = rng.uniform(1.5, 3, size=(200, 3)).astype(np.float32)  # all outside the box
    p, marked = mi.Point3f(pts.T), rng.random(200) < 0.3
    got = field.features(p, mi.Bool(np.ones(200, bool)), mi.Bool(marked))
    u = field.outer_unit(p)
    coarse = field._lookup("outer_features", corners(u, field.outer_occupancy.shape))
    detail = field._lookup("outer_detail", hashed_corners(u, 16, 16 ** 3))
    for c in range(cfg.features):
        add = np.where(marked, np.asarray(detail[c]), 0.0) if c < DETAIL_CHANNELS else 0.0
        assert np.allclose(np.asarray(got[c]), np.asarray(coarse[c]) + add, atol=1e-5)
    dr.backward(sum(dr.sum(f) for f in got))
    grad = np.asarray(dr.grad(params["outer_detail"]))
    assert grad.sum() == pytest.approx(DETAIL_CHANNELS * marked.sum(), rel=1e-4)


def test_a_checkpoints_detail_grid_keeps_the_rows_it_was_hashed_into():
    """A run fitted when the detail grid held fewer rows (DETAIL_SLOTS was 2^21) renders with its own rows."""
    from radiance.errors import InputError
    from radiance.field.cells import hashed_corners
    from radiance.field.grid import DETAIL_CHANNELS

    cfg = FieldConfig(grid_res=8, grid_res_start=8, features=6, hidden=8, outer_res=4, outer_detail=16)
    field = VoxelField(cfg, [-1] * 3, [1] * 3, outer_near=0.5)
    state = field.state(field.initial_params())
    rng = np.random.default_rng(5)
    state["outer_detail"] = rng.normal(size=(1000, DETAIL_CHANNELS)).astype(np.float32)  # 16^3 cells in 1000 rows
    field.load(field.params_from_state(state))
    assert field.detail_slots == 1000
    p = mi.Point3f(rng.uniform(-3, 3, size=(3, 200)).astype(np.float32))
    got = field._outer_features(p)
    u = field.outer_unit(p)
    coarse = field._lookup("outer_features", corners(u, field.outer_occupancy.shape))
    detail = field._lookup("outer_detail", hashed_corners(u, 16, 1000))
    for c in range(DETAIL_CHANNELS):
        assert np.allclose(np.asarray(got[c]), np.asarray(coarse[c]) + np.asarray(detail[c]), atol=1e-5)
    state["outer_detail"] = np.zeros((16 ** 3 + 1, DETAIL_CHANNELS), np.float32)  # more rows than cells
    with pytest.raises(InputError, match="--outer-detail"):
        VoxelField(cfg, [-1] * 3, [1] * 3, outer_near=0.5).params_from_state(state)
