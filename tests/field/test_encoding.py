"""The positional encoding against its formula, in both feature orders."""

import mitsuba as mi
import numpy as np
import pytest

from radiance.field.encoding import positional_encoding


def encode(x: np.ndarray, freqs: int, interleaved: bool = False) -> np.ndarray:
    """(features, N) numpy encoding of (C, N) values."""
    out = positional_encoding([mi.Float(r.astype(np.float32)) for r in x], freqs, interleaved)
    return np.array([np.asarray(v) for v in out])


def test_positional_encoding_matches_its_formula():
    # gamma(x) = [x, sin(2^0 x), cos(2^0 x), ..., sin(2^(L-1) x), cos(2^(L-1) x)], each term a 3-vector.
    x = np.random.default_rng(0).uniform(-1, 1, (3, 5))
    out = encode(x, 10)
    assert out.shape == (3 * (1 + 2 * 10), 5)  # 63 inputs for positions, as in the paper
    want = [x] + [f(2.0 ** k * x) for k in range(10) for f in (np.sin, np.cos)]
    np.testing.assert_allclose(out, np.concatenate(want), atol=2e-4)  # float32 sin of arguments up to 512
    assert out[3, 0] == pytest.approx(np.sin(x[0, 0]), abs=1e-6) and out[6, 0] == pytest.approx(np.cos(x[0, 0]), abs=1e-6)


def test_interleaved_order_pairs_each_components_sine_and_cosine():
    # [d, sin(d_x), cos(d_x), sin(d_y), cos(d_y), sin(d_z), cos(d_z), sin(2 d_x), cos(2 d_x), ...]: the same
    # values as the grouped order, each frequency's 6 features permuted.
    x = np.random.default_rng(1).uniform(-1, 1, (3, 4))
    out = encode(x, 3, interleaved=True)
    want = [x] + [f(2.0 ** k * x[c:c + 1]) for k in range(3) for c in range(3) for f in (np.sin, np.cos)]
    np.testing.assert_allclose(out, np.concatenate(want), atol=1e-6)
    grouped = encode(x, 3)
    perm = [0, 1, 2] + [3 + 6 * k + j for k in range(3) for j in (0, 3, 1, 4, 2, 5)]
    np.testing.assert_array_equal(out, grouped[perm])  # bit for bit: the same products, reordered
