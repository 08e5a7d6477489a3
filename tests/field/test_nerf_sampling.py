"""NeRF pieces without rendering: stratified and inverse-transform sampling, merging."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from radiance.field.nerf import PDF_PADDING, merge_sorted, sample_pdf, segment_lengths


def test_inverse_transform_sampling_draws_from_the_coarse_weights():
    # One ray, coarse samples at 0.5, 1.5, ..., 9.5: the bins between midpoints are [1, 2], ..., [8, 9],
    # bin b holding coarse sample b + 1, with probability (w[b + 1] + 1e-5) / sum.
    n, m = 10, 200_000
    t = np.arange(n, dtype=np.float32) + 0.5
    w = np.zeros(n, dtype=np.float32)
    w[[0, 2, 3, 7, 9]] = [5.0, 0.3, 0.1, 0.6, 5.0]  # the end weights are not part of the pdf
    u = np.sort(np.random.default_rng(1).uniform(0, 1, m)).astype(np.float32)
    t_f, b = sample_pdf(mi.Float(t), mi.Float(w), 1, n, mi.Float(u), m)
    t_f, b = np.asarray(t_f), np.asarray(b)
    p = w[1:-1] + PDF_PADDING
    p /= p.sum()
    counts = np.histogram(t_f, bins=np.arange(1.0, 10.0))[0]
    # multinomial: each count within 5 standard deviations of its expectation
    assert np.all(np.abs(counts - m * p) <= 5 * np.sqrt(m * p * (1 - p)) + 1), (counts, m * p)
    assert np.array_equal(np.floor(t_f).astype(int) - 1, b)  # the reported bin is the one sampled
    inside = (t_f[b == 6] - 7.0)  # uniform within a bin: the pdf is piecewise constant
    assert np.histogram(inside, bins=4, range=(0, 1))[0] == pytest.approx([len(inside) / 4] * 4, rel=0.05)
    assert np.all(np.diff(t_f) >= 0)  # sorted u gives sorted samples


def test_empty_ray_samples_uniformly():
    t = np.linspace(0.0, 1.0, 6, dtype=np.float32)
    u = (np.arange(8, dtype=np.float32) + 0.5) / 8
    t_f, _ = sample_pdf(mi.Float(t), dr.zeros(mi.Float, 6), 1, 6, mi.Float(u), 8)
    lo, hi = 0.5 * (t[0] + t[1]), 0.5 * (t[-2] + t[-1])
    np.testing.assert_allclose(np.asarray(t_f), lo + u * (hi - lo), atol=1e-6)


def test_merge_sorted_matches_a_sort_per_ray():
    rng = np.random.default_rng(2)
    n_rays, n, m = 50, 16, 24
    t = np.sort(rng.uniform(0, 3, (n_rays, n)), axis=1).astype(np.float32)
    w = rng.exponential(1.0, (n_rays, n)).astype(np.float32) * (rng.uniform(size=(n_rays, n)) < 0.3)
    u = np.sort(rng.uniform(0, 1, (n_rays, m)), axis=1).astype(np.float32)
    t_f, b = sample_pdf(mi.Float(t.ravel()), mi.Float(w.ravel()), n_rays, n, mi.Float(u.ravel()), m)
    merged = np.asarray(merge_sorted(mi.Float(t.ravel()), t_f, b, n_rays, n, m)).reshape(n_rays, n + m)
    want = np.sort(np.concatenate([t, np.asarray(t_f).reshape(n_rays, m)], axis=1), axis=1)
    np.testing.assert_array_equal(merged, want)


def test_segment_lengths_run_to_the_next_sample_then_the_box_exit():
    t = mi.Float([0.5, 1.0, 2.5, 0.1, 0.2, 0.4])
    seg = np.asarray(segment_lengths(t, mi.Float([3.0, 1.0]), 2, 3))
    np.testing.assert_allclose(seg, [0.5, 1.5, 0.5, 0.1, 0.2, 0.6], atol=1e-6)
