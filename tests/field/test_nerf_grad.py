"""The NeRF network (BLAS passes) against cooperative vectors and finite differences, and the MlpField's
render gradient against finite differences."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from radiance.config import NerfConfig
from radiance.field.blas import CHUNK
from radiance.field.nerf import COARSE_KEY, FINE_KEY, MlpField
from radiance.field.nerf_net import NerfNet


def run(net, weights: np.ndarray, x: np.ndarray, pos_dim: int, keep_every: int = 1):
    """(raw density, colour logits (3, N), d loss / d weights) for loss = sum(s^2 + 2 c0 - c1 + c2^2) over
    every keep_every-th sample (the others get exactly zero output gradients, as empty space does)."""
    w = mi.Float(weights.astype(np.float32))
    dr.enable_grad(w)
    xs = [mi.Float(r.astype(np.float32)) for r in x]
    s, c = net(w, xs[:pos_dim], xs[pos_dim:])
    kept = dr.arange(mi.UInt32, x.shape[1]) % keep_every == 0
    dr.backward(dr.sum(dr.select(kept, s * s + 2.0 * c.x - c.y + c.z * c.z, 0.0)))
    return np.asarray(s), np.stack([np.asarray(v) for v in c]), np.asarray(dr.grad(w))


# skip placement; one and two blocks; every sample or every 3rd with a gradient (the compacted backward)
@pytest.mark.parametrize("skip, width, keep_every", [(0, 7, 1), (1, CHUNK + 333, 1), (1, CHUNK + 333, 3)])
def test_blas_network_matches_cooperative_vectors(skip, width, keep_every):
    kw = dict(pos_dim=9, dir_dim=6, layers=3, width=16, skip=skip, dir_width=8, seed=4)
    blas, coop = NerfNet(**kw, blas=True), NerfNet(**kw, blas=False)
    x = np.random.default_rng(0).normal(size=(15, width))
    weights = np.asarray(coop.initial)
    for a, b in zip(run(blas, weights, x, 9, keep_every), run(coop, weights, x, 9, keep_every)):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-4 * np.abs(b).max())


def test_network_gradient_matches_finite_differences():
    net = NerfNet(pos_dim=5, dir_dim=3, layers=3, width=8, skip=1, dir_width=4, seed=2, blas=True)
    rng = np.random.default_rng(3)
    x = rng.normal(size=(8, 11))
    weights = np.asarray(net.initial).astype(np.float64)
    grad = run(net, weights, x, 5)[2]

    def loss(w):
        s, c, _ = run(net, w, x, 5)
        s, c = s.astype(np.float64), c.astype(np.float64)
        return (s * s + 2 * c[0] - c[1] + c[2] ** 2).sum()

    eps = 1e-3  # small enough not to cross a ReLU kink, large for float32 forward passes
    for k in rng.choice(weights.size, 16, replace=False):
        d = np.zeros_like(weights)
        d[k] = eps
        fd = (loss(weights + d) - loss(weights - d)) / (2 * eps)
        assert grad[k] == pytest.approx(fd, rel=2e-2, abs=2e-3), k


def test_render_gradient_matches_finite_differences():
    # A small field; the fine net's weights do not move the samples, so FD of the fine colour is exact, and
    # the coarse colour depends on the coarse weights only through shading (stratified samples are fixed).
    cfg = NerfConfig(pos_freqs=2, dir_freqs=1, layers=2, width=8, skip=0, dir_width=4, coarse_samples=8,
                     fine_samples=8)
    field = MlpField(cfg, [-1, -1, -1], [1, 1, 1], seed=5)
    rng = np.random.default_rng(6)
    o = -2.0 * np.ones((6, 3)) + rng.normal(scale=0.2, size=(6, 3))
    d = np.array([1.0, 1.0, 1.0]) + rng.normal(scale=0.1, size=(6, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    origins, dirs = mi.Array3f(o.T.astype(np.float32)), mi.Array3f(d.T.astype(np.float32))
    jitter = mi.Float(rng.uniform(size=6).astype(np.float32))
    bg = mi.Array3f(0.2, 0.5, 0.8)
    base = {k: np.asarray(v).astype(np.float64) * 4.0 for k, v in field.initial_params().items()}  # denser

    def render(params, key, grad=False):
        ws = {k: mi.Float(v.astype(np.float32)) for k, v in params.items()}
        for w in ws.values():
            dr.enable_grad(w)  # a training render: stratified samples seeded by jitter
        field.load(ws)
        out = field.render(origins, dirs, jitter, bg)
        rgb = out.rgb if key == FINE_KEY else out.coarse_rgb
        value = dr.sum(rgb.x + 2.0 * rgb.y - rgb.z)
        if grad:
            dr.backward(value)
            return np.asarray(dr.grad(ws[key]))
        return float(value[0])

    for key in (FINE_KEY, COARSE_KEY):
        grad = render(base, key, grad=True)
        assert np.abs(grad).max() > 1e-4  # the check is not vacuous
        eps = 1e-3
        for k in np.argsort(-np.abs(grad))[:6]:
            plus, minus = {**base}, {**base}
            plus[key] = base[key].copy()
            minus[key] = base[key].copy()
            plus[key][k] += eps
            minus[key][k] -= eps
            fd = (render(plus, key) - render(minus, key)) / (2 * eps)
            assert grad[k] == pytest.approx(fd, rel=3e-2, abs=1e-3), (key, k)
