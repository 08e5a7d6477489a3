"""MlpField: the original MLP NeRF (Mildenhall et al. 2020) behind the same interface as VoxelField.

Positions are normalised to [-1, 1] over the scene box (its centre, half its longest side), then encoded as
gamma(x) = [x, sin(2^0 x), cos(2^0 x), ..., sin(2^(L-1) x), cos(2^(L-1) x)] (the reference code's
formula: no pi factor), L = 10 for positions and 4 for unit view directions. Each of the two networks
(coarse, fine) is ``layers`` x ``width`` ReLU layers with the encoded position concatenated again
([x, h]) to the output of trunk layer ``skip`` (0-based, as the reference code's ``skips=[4]``: the
paper's "fifth layer's activation"), raw density from the trunk (sigma = ReLU(raw), 1 / world unit),
then a linear ``width`` bottleneck, concatenated with the encoded direction, one ``dir_width`` ReLU layer
and sigmoid colour.

Sampling along each ray's chord through the scene box [t_in, t_out] (world units): ``coarse_samples``
stratified samples (random within equal bins while training, bin centres otherwise), then
``fine_samples`` drawn by inverse-transform sampling of the coarse weights (piecewise-constant pdf on
the bins between coarse midpoints, weights + 1e-5, detached), merged with the coarse ones in depth
order without a sort; the fine network shades all of them. A sample's segment runs to the next sample,
the last one's to the box exit. Rays that miss the box see only the background.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from radiance.config import NerfConfig
from radiance.field.encoding import positional_encoding
from radiance.field.nerf_net import NerfNet
from radiance.field.volume import RayOutput, ray_box, ray_sum, sigmoid, sum_before

COARSE_KEY, FINE_KEY = "nerf.coarse", "nerf.fine"
PDF_PADDING = 1e-5  # added to every coarse weight before inverse-transform sampling (reference code)


@dataclass
class NerfOutput(RayOutput):
    """RayOutput of the fine network plus the coarse network's colour (Array3f (n_rays,)) for its loss."""

    coarse_rgb: mi.Array3f | None = None


# ---------------------------------------------------------------- sampling (pure Dr.Jit)

def stratified_t(t_in: mi.Float, t_out: mi.Float, ray: mi.UInt32, k: mi.UInt32, n: int, u: mi.Float) -> mi.Float:
    """t (world units) of sample k of n in ray ``ray``'s chord [t_in, t_out]: bin k, offset u in [0, 1)."""
    near = dr.gather(mi.Float, t_in, ray)
    return near + (mi.Float(k) + u) * (1.0 / n) * (dr.gather(mi.Float, t_out, ray) - near)


def sample_pdf(t: mi.Float, w: mi.Float, n_rays: int, n: int, u: mi.Float, m: int) -> tuple[mi.Float, mi.UInt32]:
    """Inverse-transform sampling of the coarse weights, ``m`` samples per ray.

    t, w: Float (n_rays * n,) coarse sample distances (sorted per ray) and compositing weights, ray by ray.
    The pdf is piecewise constant on the n - 2 bins between the n - 1 midpoints of t, proportional to
    w[1:-1] + 1e-5 (bin b holds coarse sample b + 1). u: Float (n_rays * m,) in [0, 1), sorted per ray.
    Returns the samples' t (sorted per ray when u is) and their bin index b, both (n_rays * m,).
    """
    nb = n - 2
    b_idx = dr.arange(mi.UInt32, n_rays * nb)
    b_ray = b_idx // nb
    wb = dr.gather(mi.Float, w, b_ray * n + (b_idx - b_ray * nb) + 1) + PDF_PADDING
    cum = dr.block_prefix_sum(wb, nb, exclusive=False)  # cum[b] = sum of bins <= b (unnormalised cdf)
    total = dr.block_sum(wb, nb)  # (n_rays,)
    idx = dr.arange(mi.UInt32, n_rays * m)
    ray = idx // m
    target = u * dr.gather(mi.Float, total, ray)
    base = ray * nb
    # b = number of bins whose cumulative weight is <= target: the first bin with cum > target.
    b = dr.binary_search(0, nb - 1, lambda j: dr.gather(mi.Float, cum, base + j) <= target)
    hi = dr.gather(mi.Float, cum, base + b)
    width = dr.gather(mi.Float, wb, base + b)
    frac = dr.clip((target - (hi - width)) / width, 0.0, 1.0)
    t0 = dr.gather(mi.Float, t, ray * n + b)
    t1 = dr.gather(mi.Float, t, ray * n + b + 1)
    t2 = dr.gather(mi.Float, t, ray * n + b + 2)
    lo_edge, hi_edge = 0.5 * (t0 + t1), 0.5 * (t1 + t2)  # bin b spans the midpoints around sample b + 1
    return lo_edge + frac * (hi_edge - lo_edge), b


def merge_sorted(t_c: mi.Float, t_f: mi.Float, b_f: mi.UInt32, n_rays: int, n: int, m: int) -> mi.Float:
    """Per ray, the n coarse and m fine distances merged in increasing order (Float (n_rays * (n + m),)).

    Both inputs are sorted per ray; fine sample i of bin b has c = b + 1 + (t > t_c[b + 1]) coarse samples
    before it, so it lands at i + c, and coarse sample k lands at k + (fine samples with c <= k).
    """
    idx_f = dr.arange(mi.UInt32, n_rays * m)
    ray_f = idx_f // m
    before = b_f + 1 + dr.select(t_f > dr.gather(mi.Float, t_c, ray_f * n + b_f + 1), 1, 0)
    # Opaque zeros: scattering into a zeros literal bakes its (per-step) size into the kernel.
    hist = dr.opaque(mi.UInt32, 0, n_rays * (n + 1))
    # Direct: the automatic choice (per-thread copies, "expand") bakes the per-step size into the kernel.
    dr.scatter_reduce(dr.ReduceOp.Add, hist, mi.UInt32(1), ray_f * (n + 1) + before, mode=dr.ReduceMode.Direct)
    fine_upto = dr.block_prefix_sum(hist, n + 1, exclusive=False)  # fine samples with c <= k, per (ray, k)
    idx_c = dr.arange(mi.UInt32, n_rays * n)
    ray_c = idx_c // n
    k = idx_c - ray_c * n
    out = dr.opaque(mi.Float, 0, n_rays * (n + m))
    dr.scatter(out, t_c, ray_c * (n + m) + k + dr.gather(mi.UInt32, fine_upto, ray_c * (n + 1) + k))
    dr.scatter(out, t_f, ray_f * (n + m) + (idx_f - ray_f * m) + before)
    return out


def segment_lengths(t: mi.Float, t_out: mi.Float, n_rays: int, n: int) -> mi.Float:
    """Distance from each sample to the next of its ray (the last: to the box exit t_out (n_rays,))."""
    idx = dr.arange(mi.UInt32, n_rays * n)
    ray = idx // n
    last = idx - ray * n == n - 1
    nxt = dr.select(last, dr.gather(mi.Float, t_out, ray), dr.gather(mi.Float, t, idx + 1, ~last))
    return dr.maximum(nxt - t, 0.0)


# ---------------------------------------------------------------- the field

class MlpField:
    """Coarse + fine NeRF MLPs over a world box (only the rays' chords through it are sampled).

    box_min, box_max: (3,) world-space corners; the optimizer owns both networks' flat weight buffers.
    """

    def __init__(self, cfg: NerfConfig, box_min, box_max, seed: int = 0):
        if cfg.coarse_samples < 3 or cfg.fine_samples < 1:
            raise ValueError("NeRF needs at least 3 coarse samples and 1 fine sample per ray")
        self.cfg = cfg
        self.box_min = np.asarray(box_min, dtype=np.float64)
        self.box_max = np.asarray(box_max, dtype=np.float64)
        self.half = 0.5 * float((self.box_max - self.box_min).max())
        pos_dim, dir_dim = 3 * (1 + 2 * cfg.pos_freqs), 3 * (1 + 2 * cfg.dir_freqs)
        self.coarse = NerfNet(pos_dim, dir_dim, cfg.layers, cfg.width, cfg.skip, cfg.dir_width, seed=seed)
        self.fine = NerfNet(pos_dim, dir_dim, cfg.layers, cfg.width, cfg.skip, cfg.dir_width, seed=seed + 1)
        self.weights = {COARSE_KEY: self.coarse.initial, FINE_KEY: self.fine.initial}

    @property
    def center(self) -> np.ndarray:
        """(3,) world-space centre of the box."""
        return 0.5 * (self.box_min + self.box_max)

    def initial_params(self) -> dict:
        """Parameters for the optimizer: the coarse and fine networks' flat weight buffers (Float)."""
        return {COARSE_KEY: self.coarse.initial, FINE_KEY: self.fine.initial}

    def load(self, params) -> None:
        """Take the current weights (from the optimizer) for the next render."""
        self.weights = {COARSE_KEY: params[COARSE_KEY], FINE_KEY: params[FINE_KEY]}

    def shade(self, net: NerfNet, weights: mi.Float, p: mi.Array3f, d: mi.Array3f) -> tuple[mi.Float, mi.Array3f]:
        """Density (1 / world unit) and colour (sRGB-encoded, [0, 1]) at world points p seen along d."""
        q = (p - mi.Array3f(self.center)) * (1.0 / self.half)  # the box's longest side spans [-1, 1]
        raw, logits = net(weights, positional_encoding([q.x, q.y, q.z], self.cfg.pos_freqs),
                          positional_encoding([d.x, d.y, d.z], self.cfg.dir_freqs))
        return dr.maximum(raw, 0.0), sigmoid(logits)

    def composite(self, net, weights, o, d, t, seg, n_rays: int, n: int, rays, n_out: int, background):
        """Shade n samples per ray at distances t, composite them; per-ray sums land at indices ``rays``."""
        idx = dr.arange(mi.UInt32, n_rays * n)
        ray = idx // n
        dirs = dr.gather(mi.Array3f, d, ray)
        sigma, rgb = self.shade(net, weights, dr.gather(mi.Array3f, o, ray) + t * dirs, dirs)
        tau = sigma * seg  # optical depth of each segment
        # render.composite_weights with the starts of this regular layout (its scatter would bake n_rays)
        w = dr.exp(-sum_before(tau, ray * n)) * (1.0 - dr.exp(-tau))
        out_ray = dr.gather(mi.UInt32, rays, ray)
        opacity = ray_sum(w, out_ray, n_out)
        color = ray_sum(w * rgb, out_ray, n_out) + (1.0 - opacity) * background
        return w, color, opacity, ray_sum(w * t, out_ray, n_out)

    def render(self, origins: mi.Array3f, dirs: mi.Array3f, jitter: mi.Float, background: mi.Array3f) -> NerfOutput:
        """Render n_rays rays: coarse pass, importance sampling, fine pass.

        jitter: Float (n_rays,) seeds the stratified offsets while training (weights with gradients);
        evaluation renders (no gradients) sample deterministically. background: Array3f of width 1 or n_rays.
        """
        cfg = self.cfg
        n_rays = dr.width(origins)
        t_in, t_out = ray_box(origins, dirs, self.box_min, self.box_max)
        rays = dr.compress(t_in < t_out)  # only rays through the box get samples
        n_hit = dr.width(rays)
        if n_hit == 0:
            zero = dr.zeros(mi.Float, n_rays)
            bg = mi.Array3f(background) + mi.Array3f(zero)
            return NerfOutput(rgb=bg, opacity=zero, depth=zero, n_density=0, n_color=0, coarse_rgb=bg)
        o, d = dr.gather(mi.Array3f, origins, rays), dr.gather(mi.Array3f, dirs, rays)
        t_in, t_out = dr.gather(mi.Float, t_in, rays), dr.gather(mi.Float, t_out, rays)
        training = dr.grad_enabled(self.weights[COARSE_KEY]) or dr.grad_enabled(self.weights[FINE_KEY])
        seed = dr.reinterpret_array(mi.UInt32, dr.gather(mi.Float, jitter, rays))

        def offsets(count: int, stream: int) -> tuple[mi.UInt32, mi.UInt32, mi.Float]:
            idx = dr.arange(mi.UInt32, n_hit * count)
            ray = idx // count
            if not training:
                return ray, idx - ray * count, dr.full(mi.Float, 0.5, n_hit * count)
            u = mi.sample_tea_float32(dr.gather(mi.UInt32, seed, ray), idx - ray * count + stream)
            return ray, idx - ray * count, u

        # ---- coarse: stratified samples
        nc, nf = cfg.coarse_samples, cfg.fine_samples
        ray, k, u = offsets(nc, 0)
        t_c = stratified_t(t_in, t_out, ray, k, nc, u)
        seg_c = segment_lengths(t_c, t_out, n_hit, nc)
        w_c, rgb_c, _, _ = self.composite(self.coarse, self.weights[COARSE_KEY], o, d, t_c, seg_c, n_hit, nc,
                                          rays, n_rays, background)
        # ---- fine: inverse-transform samples of the coarse weights, merged in depth order
        ray, i, u = offsets(nf, nc)
        t_f, b_f = sample_pdf(t_c, dr.detach(w_c), n_hit, nc, (mi.Float(i) + u) * (1.0 / nf), nf)
        t_all = merge_sorted(t_c, t_f, b_f, n_hit, nc, nf)
        seg = segment_lengths(t_all, t_out, n_hit, nc + nf)
        _, rgb, opacity, depth = self.composite(self.fine, self.weights[FINE_KEY], o, d, t_all, seg, n_hit,
                                                nc + nf, rays, n_rays, background)
        n_samples = n_hit * (2 * nc + nf)
        return NerfOutput(rgb=rgb, opacity=opacity, depth=depth, n_density=n_samples, n_color=n_samples,
                          coarse_rgb=rgb_c)

    # ------------------------------------------------------------ checkpoints
    def state(self, params) -> dict[str, np.ndarray]:
        """Plain arrays that rebuild this field (for npz checkpoints): both weight buffers."""
        return {"coarse": np.asarray(params[COARSE_KEY]), "fine": np.asarray(params[FINE_KEY])}

    def params_from_state(self, state: dict) -> dict:
        """Parameters (for the optimizer) from ``state``'s arrays; ValueError when sizes do not match."""
        out = {}
        for key, name, net in ((COARSE_KEY, "coarse", self.coarse), (FINE_KEY, "fine", self.fine)):
            if name not in state:
                raise KeyError(f"field.{name}")
            weights = type(net.initial)(np.asarray(state[name], dtype=np.float32))
            if dr.width(weights) != dr.width(net.initial):
                raise ValueError(f"{name} network has {dr.width(weights)} weights, the config needs "
                                 f"{dr.width(net.initial)}")
            out[key] = weights
        return out
