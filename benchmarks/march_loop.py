"""One symbolic loop per ray with a PRB adjoint against radiance's wavefront render, on a fitted run.

The loop renderer is the structure of Mitsuba's radiance-field integrator (and of the peer in
benchmarks/peers.py): march each ray in a Dr.Jit symbolic loop, look the grids up at every step, and
differentiate by marching again with the ray's adjoint (path-replay backpropagation), scattering each
sample's gradient straight into dense gradient grids. Deferred shading needs three marches: the
feature sum and opacity, then (after the decoder has its per-ray shift) the colour, then the adjoint.
The wavefront render (VoxelField.render) lists every occupied sample first and works on flat arrays.
Both run the same batch from the same checkpoint, forward and backward (no optimizer step; the
wavefront's gradients dense, as the loop's), and the figures say where each spends its time.

For a box-only grid (no background grid, no NDC) with 4k feature channels, as the synth objects':

    .venv/bin/python benchmarks/march_loop.py out/bench/fit_speed [--batch-rays 4096] [--steps 5]
"""

from __future__ import annotations

import argparse
import time

import drjit as dr
import mitsuba as mi
import numpy as np

from radiance import backend
from radiance.field.cells import corners, owned
from radiance.field.grid import MIN_SHADED_OPACITY, MLP_KEY, _occupied
from radiance.field.volume import ray_box, sigmoid, softplus
from radiance.train.rays import training_rays
from radiance.train.run import load_run, open_run


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--batch-rays", type=int, default=4096)
    p.add_argument("--steps", type=int, default=5)
    args = p.parse_args()
    backend.use_variant("cpu")

    cfg, ds = load_run(args.run)
    run = open_run(args.run, None, cfg, ds)
    field = run.model.field
    if field.outer or field.ndc is not None or field.cfg.features % 4:
        raise SystemExit("march_loop: needs a box-only grid fit (no background grid, no NDC, features a multiple of 4)")
    loop = LoopMarch(field, run.opt)
    rays = training_rays(ds)
    rng = np.random.default_rng(0)
    n, bg = args.batch_rays, run.background  # the colour behind the field, as the fit used it
    rows = []
    for i in range(args.steps + 1):  # the first compiles
        ids = mi.UInt32(rng.choice(rays.count, n, replace=False).astype(np.uint32))
        jitter = mi.Float(rng.random(n).astype(np.float32))
        o, d = dr.gather(mi.Array3f, rays.origins, ids), dr.gather(mi.Array3f, rays.dirs, ids)
        target = dr.gather(mi.Array3f, rays.rgb, ids)
        dr.eval(o, d, jitter, target)
        dr.sync_thread()
        t0 = time.perf_counter()
        got = loop.step(o, d, jitter, target, bg)
        t1 = time.perf_counter()
        want = wavefront_step(field, run.opt, o, d, jitter, target, bg)
        dr.sync_thread()
        t2 = time.perf_counter()
        if i:
            rows.append((t1 - t0, t2 - t1, got, want))
    loop_s = np.mean([r[0] for r in rows])
    wave_s = np.mean([r[1] for r in rows])
    loop_n = np.mean([r[2]["samples"] for r in rows])
    wave_n = np.mean([r[3]["samples"] for r in rows])
    print(f"batch {n} rays, grid {field.res}, {args.steps} steps after one that compiles")
    print(f"loop (3 marches, PRB adjoint): {loop_s:.3f} s/step, {loop_n / n:.1f} density samples per ray (stops at "
          f"transmittance {field.weight_threshold:g}), {loop_n / loop_s / 1e6:.2f} M samples/s")
    print("  " + ", ".join(f"{k} {1e3 * np.mean([r[2]['phases'][k] for r in rows]):.0f} ms"
                           for k in rows[0][2]["phases"]))
    print(f"wavefront (VoxelField.render + backward): {wave_s:.3f} s/step, {wave_n / n:.1f} density samples per "
          f"ray, {wave_n / wave_s / 1e6:.2f} M samples/s")
    got, want = rows[-1][2], rows[-1][3]
    for key in ("density", "features"):
        a, b = got[key], want[key]
        print(f"  {key} gradient: largest difference {np.abs(a - b).max() / np.abs(b).max():.1e} of the largest value")
    print(f"  loss {got['loss']:.6f} / {want['loss']:.6f}; colour largest difference "
          f"{np.abs(got['rgb'] - want['rgb']).max():.1e}")


def wavefront_step(field, opt, o, d, jitter, target, bg) -> dict:
    """VoxelField.render and backward on dense copies of the grids (gradients on): the loss, colours,
    gradients and density samples."""
    grids = {key: mi.TensorXf(mi.Float(opt[key].array), opt[key].shape) for key in ("density", "features")}
    dr.enable_grad(*grids.values())
    field.params, field.touched, field.mlp_weights = {**grids, MLP_KEY: opt[MLP_KEY]}, None, opt[MLP_KEY]
    out = field.render(o, d, jitter, bg)
    loss = dr.mean(dr.squared_norm(out.rgb - target)) / 3.0
    dr.backward(loss)
    dr.eval(loss, out.rgb, *(dr.grad(g) for g in grids.values()))
    return {"loss": float(loss[0]), "rgb": np.asarray(out.rgb), "samples": out.n_density,
            **{key: np.asarray(dr.grad(g).array) for key, g in grids.items()}}


class LoopMarch:
    """The three marches over a box-only VoxelField's grids (copied out of the optimizer ``opt``)."""

    def __init__(self, field, opt):
        self.field = field
        self.mlp_weights = opt[MLP_KEY]
        self.density = owned(mi.Float(opt["density"].array))
        self.features = owned(mi.Float(opt["features"].array))
        self.packets = field.cfg.features // 4
        self.step_len = field.step * field.step_ratio
        self.max_samples = int(np.ceil(np.linalg.norm(field.box_max - field.box_min) / self.step_len)) + 1
        self.tau_scale = field.density_scale * self.step_len
        # Python floats: a Point3f built from a numpy array inside a symbolic loop reads garbage (measured:
        # NaN sums; the same expression outside a loop is right)
        self.lo = mi.ScalarPoint3f(*map(float, field.box_min))
        self.extent = mi.ScalarPoint3f(*map(float, field.box_max - field.box_min))
        dr.eval(self.density, self.features)

    def corners(self, p):
        return corners((p - self.lo) / self.extent, self.field.shape)

    def occupied(self, p):
        return _occupied(self.field._occ_array, self.field.shape, (p - self.lo) / self.extent)

    def chord(self, o, d, jitter):
        """(t_in, sample count) of each ray, as volume.march places them."""
        t_in, t_out = ray_box(o, d, self.field.box_min, self.field.box_max)
        return t_in, mi.UInt32(dr.clip(dr.ceil((t_out - t_in) / self.step_len - jitter), 0, self.max_samples))

    def point(self, o, d, t_in, k, jitter):
        """Sample k of each ray (world points), as volume.march places it."""
        return o + (t_in + (mi.Float(k) + jitter) * self.step_len) * d

    def alpha(self, c):
        """(opacity of the step, raw + shift) at corners c."""
        x = self.gather_density(c) + self.field.shift
        return 1.0 - dr.exp(-softplus(x) * self.tau_scale), x

    def gather_density(self, c):
        out = mi.Float(0.0)
        for idx, w in zip(c.index, c.weight):
            out = dr.fma(w, dr.gather(mi.Float, self.density, idx), out)
        return out

    def gather_features(self, c, packets=None):
        """The first ``packets`` Vector4f packets of the features at corners c (all by default)."""
        out = [mi.Vector4f(0.0) for _ in range(packets or self.packets)]
        for idx, w in zip(c.index, c.weight):
            for j in range(len(out)):
                out[j] = dr.fma(w, dr.gather(mi.Vector4f, self.features, idx * self.packets + j), out[j])
        return out

    @staticmethod
    def scatter(grad, c, values, stride: int) -> None:
        """Adds ``values`` (one per packet of a cell's ``stride``) times each corner's weight into ``grad``."""
        for idx, w in zip(c.index, c.weight):
            for j, g in enumerate(values):
                dr.scatter_add(grad, w * g, idx * stride + j)

    def step(self, o, d, jitter, target, bg) -> dict:
        """Forward (feature sum, decoder, colour) and PRB backward of the colour MSE; gradients dense."""
        n = dr.width(o)
        clock = Clock()
        with dr.suspend_grad():
            feats, opacity, samples = _sums(self, o, d, jitter)
            dr.eval(feats, opacity, samples)
        clock.lap("march 1 (feature sums)")
        flat = [mi.Float(v) for packet in feats for v in packet]
        leaf_opacity = mi.Float(opacity)
        dr.enable_grad(flat, leaf_opacity)
        self.field.mlp_weights = self.mlp_weights
        norm = dr.rcp(dr.maximum(leaf_opacity, MIN_SHADED_OPACITY))
        shift = self.field.shading([f * norm for f in flat], d)
        s = dr.detach(shift)
        dr.eval(s)
        clock.lap("decoder")
        with dr.suspend_grad():
            rgb_sum, slope = _colour(self, o, d, jitter, s)
            dr.eval(rgb_sum, slope)
        clock.lap("march 2 (colour)")
        rgb = rgb_sum + (1.0 - opacity) * bg
        g_rgb = (rgb - target) * (2.0 / (3.0 * n))
        loss = dr.mean(dr.squared_norm(rgb - target)) / 3.0
        dr.backward_from(shift * (g_rgb * slope))  # the decoder: d loss / d shift = g_rgb * sum w c (1 - c)
        g_flat = dr.grad(flat)
        g_feats = [mi.Vector4f(*g_flat[4 * j:4 * j + 4]) for j in range(self.packets)]
        g_opacity = dr.grad(leaf_opacity) - dr.dot(g_rgb, bg)
        g_total = dr.dot(g_rgb, rgb_sum) + g_opacity * opacity  # the adjoint of the whole ray
        for gj, fj in zip(g_feats, feats):
            g_total += dr.dot(gj, fj)
        dr.eval(g_rgb, g_feats, g_opacity, g_total)
        clock.lap("decoder")
        grad_density = dr.zeros(mi.Float, dr.width(self.density))
        grad_features = dr.zeros(mi.Float, dr.width(self.features))
        dr.make_opaque(grad_density, grad_features)  # in memory now, not at the first scatter
        clock.lap("zeroed gradient grids")
        with dr.suspend_grad():
            _adjoint(self, o, d, jitter, s, g_rgb, g_feats, g_opacity, g_total, grad_density, grad_features)
            dr.eval(grad_density, grad_features)
        clock.lap("march 3 (adjoint, scatters)")
        return {"loss": float(loss[0]), "rgb": np.asarray(rgb), "samples": int(dr.sum(samples)[0]),
                "density": np.asarray(grad_density), "features": np.asarray(grad_features), "phases": clock.laps}


class Clock:
    """Wall time of a step's phases (seconds, summed by name), each read after the kernels finished."""

    def __init__(self):
        self.laps: dict[str, float] = {}
        dr.sync_thread()
        self.t = time.perf_counter()

    def lap(self, name: str) -> None:
        dr.sync_thread()
        now = time.perf_counter()
        self.laps[name] = self.laps.get(name, 0.0) + now - self.t
        self.t = now


def _fma_all(w, values, sums):
    return [dr.fma(w, v, acc) for v, acc in zip(values, sums)]


def _dot_all(values, grads):
    q = mi.Float(0.0)
    for v, g in zip(values, grads):
        q += v.x * g.x + v.y * g.y + v.z * g.z + v.w * g.w
    return q


def _feature_grads(w, col, g_rgb, g_feats):
    """Each packet's gradient of one sample: w g_F, plus the colour's w c (1 - c) g_rgb on the first three."""
    dcol = w * col * (1.0 - col) * g_rgb
    out = [w * g for g in g_feats]
    out[0] = out[0] + mi.Vector4f(dcol.x, dcol.y, dcol.z, 0.0)
    return out


@dr.syntax
def _sums(m, o, d, jitter):
    """March 1: per ray, the weighted feature sum (Vector4f packets), opacity and density samples."""
    t_in, count = m.chord(o, d, jitter)
    k = mi.UInt32(0)
    T = mi.Float(1.0)
    opacity = mi.Float(0.0)
    feats = [mi.Vector4f(0.0) for _ in range(m.packets)]
    samples = mi.UInt32(0)
    active = k < count
    while active:
        p = m.point(o, d, t_in, k, jitter)
        if m.occupied(p):
            c = m.corners(p)
            alpha, _ = m.alpha(c)
            w = T * alpha
            opacity += w
            samples += 1
            if w > m.field.weight_threshold:
                feats = _fma_all(w, m.gather_features(c), feats)
            T = T * (1.0 - alpha)
        k += 1
        active = (k < count) & (T > m.field.weight_threshold)
    return feats, opacity, samples

@dr.syntax
def _colour(m, o, d, jitter, s):
    """March 2: per ray, the composited colour and sum w c (1 - c), with the decoder's shift s."""
    t_in, count = m.chord(o, d, jitter)
    k = mi.UInt32(0)
    T = mi.Float(1.0)
    rgb = mi.Array3f(0.0)
    slope = mi.Array3f(0.0)
    active = k < count
    while active:
        p = m.point(o, d, t_in, k, jitter)
        if m.occupied(p):
            c = m.corners(p)
            alpha, _ = m.alpha(c)
            w = T * alpha
            if w > m.field.weight_threshold:
                f = m.gather_features(c, 1)[0]
                col = sigmoid(mi.Array3f(f.x, f.y, f.z) + s)
                rgb = dr.fma(w, col, rgb)
                slope = dr.fma(w, col * (1.0 - col), slope)
            T = T * (1.0 - alpha)
        k += 1
        active = (k < count) & (T > m.field.weight_threshold)
    return rgb, slope

@dr.syntax
def _adjoint(m, o, d, jitter, s, g_rgb, g_feats, g_opacity, g_total, grad_density, grad_features):
    """March 3 (PRB): each sample's gradient from the ray's adjoint and the running sum of what the
    samples before it gave, scattered into the gradient grids."""
    t_in, count = m.chord(o, d, jitter)
    k = mi.UInt32(0)
    T = mi.Float(1.0)
    before = mi.Float(0.0)
    active = k < count
    while active:
        p = m.point(o, d, t_in, k, jitter)
        if m.occupied(p):
            c = m.corners(p)
            alpha, x = m.alpha(c)
            w = T * alpha
            q = mi.Float(g_opacity)
            if w > m.field.weight_threshold:
                f = m.gather_features(c)
                col = sigmoid(mi.Array3f(f[0].x, f[0].y, f[0].z) + s)
                q += dr.dot(g_rgb, col) + _dot_all(f, g_feats)
                m.scatter(grad_features, c, _feature_grads(w, col, g_rgb, g_feats), m.packets)
            before += w * q
            T_next = T * (1.0 - alpha)
            m.scatter(grad_density, c, [(T_next * q - (g_total - before)) * sigmoid(x) * m.tau_scale], 1)
            T = T_next
        k += 1
        active = (k < count) & (T > m.field.weight_threshold)


if __name__ == "__main__":
    main()
