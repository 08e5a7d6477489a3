"""The BLAS MLP (numpy products in a dr.CustomOp) against Dr.Jit's cooperative-vector MLP and finite differences."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from radiance.field.blas import CHUNK
from radiance.field.mlp import MLP


def run(net, weights: np.ndarray, x: np.ndarray, grad_rows: int):
    """Outputs, d loss / d weights and d loss / d (first grad_rows inputs) for loss = sum(out . c)."""
    w = mi.Float(weights)
    dr.enable_grad(w)
    xs = [mi.Float(r) for r in x]
    for v in xs[:grad_rows]:
        dr.enable_grad(v)
    out = net(w, xs)
    values = np.stack([np.asarray(o) for o in out])
    dr.backward(dr.sum(out[0] * out[0] + 2.0 * out[1] - 0.5 * out[2]))
    return (values, np.asarray(dr.grad(w)),
            np.array([np.asarray(dr.grad(v)) for v in xs[:grad_rows]]))


@pytest.mark.parametrize("width", [7, CHUNK + 333])  # one partial block; several blocks
def test_blas_mlp_matches_cooperative_vectors(width):
    blas, coop = MLP(13, 16, 2, 3, seed=3, blas=True), MLP(13, 16, 2, 3, seed=3, blas=False)
    weights = np.asarray(coop.initial)
    x = np.random.default_rng(0).normal(size=(13, width)).astype(np.float32)
    for a, b in zip(run(blas, weights, x, 5), run(coop, weights, x, 5)):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-4 * np.abs(b).max())


def test_blas_mlp_gradient_matches_finite_differences():
    net = MLP(5, 8, 2, 3, seed=1, blas=True)
    rng = np.random.default_rng(2)
    weights = np.asarray(net.initial).astype(np.float64)
    x = rng.normal(size=(5, 9))
    _, grad_w, grad_x = run(net, weights.astype(np.float32), x.astype(np.float32), 5)

    def loss(w, xx):
        out = run(net, w.astype(np.float32), xx.astype(np.float32), 0)[0].astype(np.float64)
        return (out[0] ** 2 + 2 * out[1] - 0.5 * out[2]).sum()

    eps = 1e-3  # small enough not to cross a ReLU kink, large for float32 forward passes
    for k in rng.choice(weights.size, 12, replace=False):
        d = np.zeros_like(weights)
        d[k] = eps
        fd = (loss(weights + d, x) - loss(weights - d, x)) / (2 * eps)
        assert grad_w[k] == pytest.approx(fd, rel=2e-2, abs=2e-3)
    d = np.zeros_like(x)
    d[2, 4] = eps
    fd = (loss(weights, x + d) - loss(weights, x - d)) / (2 * eps)
    assert grad_x[2, 4] == pytest.approx(fd, rel=2e-2, abs=2e-3)


def test_inputs_without_gradients_get_none():
    net = MLP(4, 8, 1, 3, seed=0, blas=True)
    w = mi.Float(net.initial)
    dr.enable_grad(w)
    xs = [mi.Float(np.linspace(-1, 1, 10, dtype=np.float32) * (k + 1)) for k in range(4)]
    dr.enable_grad(xs[1])
    dr.backward(dr.sum(net(w, xs)[0]))
    assert np.abs(np.asarray(dr.grad(xs[1]))).max() > 0
    assert not dr.grad_enabled(xs[0]) and np.asarray(dr.grad(w)).any()
