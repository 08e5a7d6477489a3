"""Trilinear lookups of flat grids, the touched-cell record, and the sparse Adam step that reads it."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from drjit.opt import Adam

from radiance.field.cells import TouchedCells, blend, corners, hashed_corners
from radiance.train.optim import SparseAdam, adam_moments

SHAPE = (5, 6, 7)  # (Z, Y, X)


def grid(channels: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(0, 1, (*SHAPE, channels)).astype(np.float32)


def points(n: int, seed: int = 1) -> mi.Point3f:
    return mi.Point3f(np.random.default_rng(seed).uniform(-0.1, 1.1, (3, n)).astype(np.float32))  # some outside


@pytest.mark.parametrize("channels", [3, 8])  # one channel at a time, and packets of 4
def test_blend_matches_drjit_textures_cell_centred_and_clamped(channels):
    values = grid(channels)
    u = points(400)
    want = mi.Texture3f(mi.TensorXf(values), use_accel=False).eval(u)
    got = blend(mi.Float(values.ravel()), channels, corners(u, SHAPE))
    for g, w in zip(got, want):
        assert np.allclose(np.asarray(g), np.asarray(w), atol=1e-5)


def test_touched_lookup_equals_the_dense_one_and_its_gradient_lands_on_each_touched_cell_once():
    values = grid(2)
    u = points(300)
    c = corners(u, SHAPE)
    dense = mi.Float(values.ravel())
    dr.enable_grad(dense)
    want = blend(dense, 2, c)
    dr.backward(dr.sum(want[0] * 3.0 + want[1]))
    dense_grad = np.asarray(dr.grad(dense))

    record = TouchedCells()
    got = record.lookup("g", mi.Float(values.ravel()), 2, corners(u, SHAPE))
    for g, w in zip(got, want):
        assert np.allclose(np.asarray(g), np.asarray(dr.detach(w)), atol=1e-6)
    dr.backward(dr.sum(got[0] * 3.0 + got[1]))
    touched = record.by_key["g"]
    cells = np.asarray(touched.cells)[:touched.count]
    assert len(np.unique(cells)) == len(cells)  # each cell once
    entries = (cells[:, None] * 2 + np.arange(2)).ravel()
    assert set(np.flatnonzero(dense_grad)) <= set(entries.tolist())  # every cell that has a gradient
    assert np.allclose(np.asarray(dr.grad(touched.values))[:entries.size], dense_grad[entries], atol=1e-5)
    with pytest.raises(RuntimeError, match="twice"):
        record.lookup("g", mi.Float(values.ravel()), 2, corners(u, SHAPE))


@pytest.mark.parametrize("channels", [1, 4])
def test_sparse_adam_moves_the_touched_entries_as_adam_does_and_leaves_the_rest_alone_in_place(channels):
    values = grid(channels)
    u = points(50, seed=3)
    opt, ref = SparseAdam(lr=0.1, sparse=("g",)), Adam(lr=0.1)
    opt["g"], ref["g"] = mi.TensorXf(values), mi.TensorXf(values)
    index, moments = opt["g"].array.index, opt.state["g"][3][1].index
    for step in range(3):
        record = opt.touched
        loss = dr.sum(dr.square(record.lookup("g", opt["g"].array, channels, corners(u, SHAPE))[0] - 2.0))
        dr.backward(loss)
        opt.step()
        dense = ref["g"]
        dr.backward(dr.sum(dr.square(blend(dense.array, channels, corners(u, SHAPE))[0] - 2.0)))
        ref.step()
    got, want = np.asarray(opt["g"]).ravel(), np.asarray(ref["g"]).ravel()
    moved = got != values.ravel()
    assert moved.any() and not moved.all()
    assert np.allclose(got[moved], want[moved], atol=1e-5)  # the same Adam where the batch looked
    assert opt["g"].array.index == index  # updated in place: no copy of the grid per step
    assert opt.state["g"][3][1].index == moments  # nor of its moments
    # the interleaved moments read back as Adam's own, untouched entries at zero
    mine, adam = adam_moments(opt, "g"), adam_moments(ref, "g")
    assert mine.t == adam.t == 3
    for a, b in ((mine.m.ravel(), adam.m), (mine.v.ravel(), adam.v)):  # (rows, packet) views, flattened
        assert np.allclose(a[moved], b[moved], rtol=1e-4, atol=1e-9) and not a[~moved].any()


def test_march_gives_every_occupied_step_inside_each_chord_ray_by_ray():
    from radiance.field.volume import march

    rng = np.random.default_rng(4)
    n, step = 64, 0.05
    o = rng.uniform(-3, 3, (n, 3)).astype(np.float32)
    d = rng.normal(0, 1, (n, 3)).astype(np.float32)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    jitter = rng.random(n).astype(np.float32)

    def occupied(p):
        return p.x > 0.2  # half the box

    s = march(mi.Array3f(o.T), mi.Array3f(d.T), [-1] * 3, [1] * 3, step, 80, mi.Float(jitter), occupied)
    got = list(zip(np.asarray(s.ray).tolist(), np.round(np.asarray(s.t), 4).tolist()))
    want = []
    for i in range(n):
        with np.errstate(divide="ignore"):
            t0, t1 = (-1 - o[i]) / d[i], (1 - o[i]) / d[i]
        t_in, t_out = max(np.minimum(t0, t1).max(), 0.0), np.maximum(t0, t1).min()
        for k in range(80):
            t = t_in + (k + jitter[i]) * step
            if t < t_out and o[i, 0] + t * d[i, 0] > 0.2:
                want.append((i, round(float(t), 4)))
    assert len(want) > 100 and len(got) == len(want)
    assert [r for r, _ in got] == [r for r, _ in want]  # ray by ray, front to back
    assert np.allclose([t for _, t in got], [t for _, t in want], atol=2e-4)


def test_hashed_corners_are_row_major_where_the_grid_fits_and_spread_over_the_slots_beyond():
    u = points(2000, seed=4)
    dense, fitted = corners(u, (16, 16, 16)), hashed_corners(u, 16, 1 << 12)  # 16^3 = 4096 rows: no hash
    for a, b in zip(dense.index + dense.weight, fitted.index + fitted.weight):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    slots = 1 << 12
    hashed = hashed_corners(u, 64, slots)  # 262144 cells in 4096 rows
    fine = corners(u, (64, 64, 64))
    for a, b in zip(fine.weight, hashed.weight):  # the same cells and weights, other rows
        assert np.array_equal(np.asarray(a), np.asarray(b))
    rows = np.concatenate([np.asarray(i) for i in hashed.index])
    cells = np.concatenate([np.asarray(i) for i in fine.index])
    assert rows.max() < slots
    x, y, z = (cells.astype(np.uint64) % 64, (cells.astype(np.uint64) // 64) % 64, cells.astype(np.uint64) // 4096)
    want = ((x * 1) ^ (y * 2654435761) ^ (z * 805459861)) % (1 << 32) & (slots - 1)  # 32-bit products
    assert np.array_equal(rows, want)
    # a cell always lands in the same row, and distinct cells fill the rows about as evenly as chance
    distinct = np.unique(cells)
    used = np.unique(want[np.unique(cells, return_index=True)[1]])
    expected = slots * (1 - np.exp(-len(distinct) / slots))
    assert len(used) > 0.9 * expected
