"""Compositing weights against numbers worked out by hand and against a NumPy reference."""

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from radiance.field.volume import composite_weights, distortion, ray_box, ray_sum


def reference_weights(tau_per_ray):
    """w_i = exp(-sum_{j<i} tau_j) * (1 - exp(-tau_i)), ray by ray."""
    out = []
    for tau in tau_per_ray:
        before = np.concatenate([[0.0], np.cumsum(tau)[:-1]])
        out.append(np.exp(-before) * (1 - np.exp(-tau)))
    return np.concatenate(out) if out else np.zeros(0)


def test_two_half_opaque_samples():
    # tau = ln 2 gives alpha = 1/2: weights 1/2 then 1/2 * 1/2; the ray's opacity is 3/4.
    w = composite_weights(mi.UInt32([0, 0]), mi.Float([math.log(2)] * 2), 1)
    assert np.asarray(w) == pytest.approx([0.5, 0.25])
    assert np.asarray(ray_sum(w, mi.UInt32([0, 0]), 1)) == pytest.approx([0.75])


def test_random_segments_match_numpy():
    rng = np.random.default_rng(3)
    counts = rng.integers(0, 40, size=300)
    counts[5] = 0  # a ray with no samples between others
    taus = [rng.exponential(0.3, size=c) for c in counts]
    ray = np.repeat(np.arange(len(counts)), counts).astype(np.uint32)
    w = composite_weights(mi.UInt32(ray), mi.Float(np.concatenate(taus).astype(np.float32)), len(counts))
    assert np.asarray(w) == pytest.approx(reference_weights(taus), abs=2e-6)
    opacity = np.asarray(ray_sum(w, mi.UInt32(ray), len(counts)))
    expected = [1 - np.exp(-t.sum()) for t in taus]
    assert opacity == pytest.approx(expected, abs=2e-6)


def test_ray_box_entry_exit():
    o = mi.Array3f([-3, 0.5], [0, 0.5], [0, 5])
    d = mi.Array3f([1, 0], [0, 0], [0, -1])
    t_in, t_out = ray_box(o, d, [-1, -1, -1], [1, 1, 1])
    assert np.asarray(t_in) == pytest.approx([2, 4]) and np.asarray(t_out) == pytest.approx([4, 6])


def test_distortion_matches_the_double_sum():
    rng = np.random.default_rng(5)
    counts = [3, 0, 5]
    t = [np.sort(rng.uniform(0, 1, c)) for c in counts]
    w = [rng.uniform(0, 0.3, c) for c in counts]
    step = 0.05
    expected = sum((wi[:, None] * wi[None] * np.abs(ti[:, None] - ti[None])).sum() + (wi**2).sum() * step / 3
                   for ti, wi in zip(t, w)) / len(counts)
    ray = mi.UInt32(np.repeat(np.arange(3), counts).astype(np.uint32))
    got = distortion(ray, mi.Float(np.concatenate(t).astype(np.float32)),
                     mi.Float(np.concatenate(w).astype(np.float32)), step, 3)
    assert float(got[0]) == pytest.approx(expected, rel=1e-5)
    steps = [rng.uniform(0.01, 0.1, c) for c in counts]  # per-sample intervals (the background grid's case)
    expected = sum((wi[:, None] * wi[None] * np.abs(ti[:, None] - ti[None])).sum() + (wi**2 * si).sum() / 3
                   for ti, wi, si in zip(t, w, steps)) / len(counts)
    got = distortion(ray, mi.Float(np.concatenate(t).astype(np.float32)),
                     mi.Float(np.concatenate(w).astype(np.float32)),
                     mi.Float(np.concatenate(steps).astype(np.float32)), 3)
    assert float(got[0]) == pytest.approx(expected, rel=1e-5)
