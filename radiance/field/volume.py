"""Ray marching, emission-absorption compositing, NDC rays and the activations, in Dr.Jit, shared by
every field (whole-image rendering: render.image).

Layout: a batch holds n_rays rays (world-space origins and unit directions). Samples are flat arrays
ordered ray by ray and, within a ray, front to back; each carries its ray's index (``ray``). Per-ray
sums are scatter-adds over ``ray``; transmittance is a segmented exclusive prefix sum of optical depth,
done as one global prefix sum in float64 minus the value at each ray's first sample (float32 would lose
the per-ray differences once the running sum over a batch reaches ~1e6).
Colours are sRGB-encoded values in [0, 1], as the dataset stores them.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi


@dataclass
class RayOutput:
    """What a renderer returns for n_rays rays.

    rgb: Array3f (n_rays,) composited colour; opacity: Float (n_rays,) in [0, 1];
    depth: Float (n_rays,) weight-summed distance along the ray (world units), not normalised by opacity
        (an NDC field: opacity x the world distance of the weight-averaged NDC distance);
    n_density, n_color: samples that reached the density lookup and the colour decoder (Python ints);
        not counted: those VoxelField's early ray termination dropped after a first lookup without
        gradients.
    distortion: Float (1,) mean distortion loss of the batch (t in box diagonals), when gradients are on.
    entropy: Float (1,) mean binary entropy of the rays' box-only opacity, when gradients and the field's
        entropy term are on.
    """

    rgb: mi.Array3f
    opacity: mi.Float
    depth: mi.Float
    n_density: int
    n_color: int
    distortion: mi.Float | None = None
    entropy: mi.Float | None = None


@dataclass
class Samples:
    """Flat front-to-back samples of a batch: ray index (UInt32), distance t (Float, world units);
    unbounded marching only: outer (Bool) marks samples outside the box, in the background region, and
    spacing (Float) is their step in disparity (1 / world units; 0 for box samples)."""

    ray: mi.UInt32
    t: mi.Float
    outer: mi.Bool | None = None
    spacing: mi.Float | None = None


def ray_box(origins: mi.Array3f, dirs: mi.Array3f, box_min, box_max) -> tuple[mi.Float, mi.Float]:
    """Entry and exit distances (Float, world units, entry >= 0) of rays through an axis-aligned box.

    Rays that miss get entry >= exit.
    """
    inv = dr.rcp(dirs)
    t_a = (mi.Array3f(box_min) - origins) * inv
    t_b = (mi.Array3f(box_max) - origins) * inv
    t_in = dr.max(dr.minimum(t_a, t_b))
    t_out = dr.min(dr.maximum(t_a, t_b))
    return dr.maximum(t_in, 0.0), t_out


def march(origins, dirs, box_min, box_max, step: float, max_samples: int, jitter: mi.Float,
          occupied) -> Samples:
    """Uniform samples every ``step`` inside the box, jittered per ray, kept only where ``occupied(p)``.

    Args:
        origins, dirs: Array3f (n_rays,) world-space rays (unit directions).
        step: spacing (world units); max_samples: samples that cover the longest chord of the box.
        jitter: Float (n_rays,) offset in [0, 1) of the first sample, in steps.
        occupied: function Point3f -> Bool, the occupancy test.
    Returns the kept samples, compacted, in ray order.
    """
    t_in, t_out = ray_box(origins, dirs, box_min, box_max)
    # each ray's samples k = 0, 1, ... at t_in + (k + jitter) step < t_out, laid out ray after ray
    count = mi.UInt32(dr.clip(dr.ceil((t_out - t_in) / step - jitter), 0, max_samples))
    ray, k = _lanes(count)
    if dr.width(ray) == 0:
        return Samples(ray=mi.UInt32(), t=mi.Float())
    t = dr.gather(mi.Float, t_in, ray) + (mi.Float(k) + dr.gather(mi.Float, jitter, ray)) * step
    p = dr.gather(mi.Array3f, origins, ray) + t * dr.gather(mi.Array3f, dirs, ray)
    sel = dr.compress((t < dr.gather(mi.Float, t_out, ray)) & occupied(p))
    if dr.width(sel) == 0:
        return Samples(ray=mi.UInt32(), t=mi.Float())
    ray, k = dr.gather(mi.UInt32, ray, sel), dr.gather(mi.UInt32, k, sel)
    t = dr.gather(mi.Float, t_in, ray) + (mi.Float(k) + dr.gather(mi.Float, jitter, ray)) * step
    return Samples(ray=ray, t=t)


def _lanes(count: mi.UInt32) -> tuple[mi.UInt32, mi.UInt32]:
    """One lane per (ray, k < count[ray]), ray by ray: each lane's ray and k (UInt32s, evaluated). Only the
    samples inside each ray's chord get a lane (the rays x longest-chord layout spent most lanes outside)."""
    start = dr.prefix_sum(count)  # exclusive
    total = int(dr.sum(count)[0])
    if total == 0:
        return mi.UInt32(), mi.UInt32()
    rays = dr.compress(count > 0)
    first = dr.zeros(mi.UInt32, total)
    dr.scatter(first, 1, dr.gather(mi.UInt32, start, rays))  # 1 at each ray's first lane
    ray = dr.gather(mi.UInt32, rays, dr.cumsum(first) - 1)
    dr.eval(ray)
    k = dr.arange(mi.UInt32, total) - dr.gather(mi.UInt32, start, ray)
    dr.eval(k)
    return ray, k


def march_unbounded(origins, dirs, box_min, box_max, step: float, max_inner: int, n_outer: int,
                    t_near: float, jitter: mi.Float, occupied, occupied_outer) -> Samples:
    """Samples inside the box every ``step`` (as ``march``), then ``n_outer`` outside it, evenly spaced in
    disparity (1/t) from where they start to infinity: a ray through the box gets them behind it, from its
    exit (free space lies in front of it, and every photo would paint floaters just before its camera), a
    ray that misses the box from ``t_near``. Starting at the exit spends them where a room behind the object
    is (from t_near, a ray through the box kept a few of them there). Samples.spacing holds each outer
    sample's disparity step (its ray's); outer samples are kept where ``occupied_outer(p)``.

    Each ray's lanes (_lanes) are its samples inside the box's chord, then its n_outer: the kept samples
    are in order, and no lane is spent on the rest of the longest chord.
    """
    t_in, t_out = ray_box(origins, dirs, box_min, box_max)
    hit = t_in < t_out
    start = dr.select(hit, dr.rcp(dr.maximum(t_out, 1e-6)), 1.0 / t_near)  # disparity of the first outer sample
    spacing = start / n_outer
    n_inner = dr.select(hit, mi.UInt32(dr.clip(dr.ceil((t_out - t_in) / step - jitter), 0, max_inner)), 0)
    dr.eval(t_in, t_out, start, spacing, n_inner)

    def place(ray, k):
        j = dr.gather(mi.Float, jitter, ray)
        before = dr.gather(mi.UInt32, n_inner, ray)
        inner = k < before
        du = dr.gather(mi.Float, spacing, ray)
        t_inner = dr.gather(mi.Float, t_in, ray) + (mi.Float(k) + j) * step
        # the last slot's disparity can round to 0 (t = inf, then NaN): keep it at 1% of a slot or more
        disparity = dr.gather(mi.Float, start, ray) - (mi.Float(mi.Int32(k) - mi.Int32(before)) + j) * du
        t_outer = dr.rcp(dr.maximum(disparity, 0.01 * du))
        valid = ~inner | (t_inner < dr.gather(mi.Float, t_out, ray))
        return dr.select(inner, t_inner, t_outer), ~inner, valid, dr.select(inner, 0.0, du)

    ray, k = _lanes(n_inner + n_outer)
    t, outer, valid, _ = place(ray, k)
    p = dr.gather(mi.Array3f, origins, ray) + t * dr.gather(mi.Array3f, dirs, ray)
    sel = dr.compress(valid & dr.select(outer, occupied_outer(p), occupied(p)))
    if dr.width(sel) == 0:
        return Samples(ray=mi.UInt32(), t=mi.Float(), outer=mi.Bool(), spacing=mi.Float())
    ray, k = dr.gather(mi.UInt32, ray, sel), dr.gather(mi.UInt32, k, sel)
    t, outer, _, du = place(ray, k)
    return Samples(ray=ray, t=t, outer=outer, spacing=du)


@dataclass
class NdcRays:
    """Rays of a batch in normalized device coordinates (frame.NdcSpace): NDC origins on the near plane
    (z' = -1) and unit NDC directions (Array3f (n_rays,)); per ray, the NDC length ``span`` of the way
    to infinity (z' = 1), and the world distance ``t_near`` to the near plane and rate ``dz`` (reference
    +z per world unit along the ray) that turn an NDC distance back into a world one (world_t)."""

    origins: mi.Array3f
    dirs: mi.Array3f
    span: mi.Float
    t_near: mi.Float
    dz: mi.Float


def ndc_rays(space, origins: mi.Array3f, dirs: mi.Array3f) -> NdcRays:
    """World rays (unit directions) -> NdcRays of ``space`` (a frame.NdcSpace). A ray is first moved along
    itself to the near plane; rays that do not point away from the reference camera's plane
    (reference dz <= 0) are given dz = 1e-6: they never reach the scene."""
    rot, shift = space.ref_from_world[:3, :3], space.ref_from_world[:3, 3]
    o = [dr.fma(origins.x, float(r[0]), dr.fma(origins.y, float(r[1]), origins.z * float(r[2]))) + float(c)
         for r, c in zip(rot, shift)]
    d = [dr.fma(dirs.x, float(r[0]), dr.fma(dirs.y, float(r[1]), dirs.z * float(r[2]))) for r in rot]
    near, (sx, sy) = space.near, space.scale
    dz = dr.maximum(d[2], 1e-6)
    t_near = (near - o[2]) / dz
    ox, oy = o[0] + t_near * d[0], o[1] + t_near * d[1]
    org = mi.Array3f(sx * ox / near, sy * oy / near, -1.0)
    step = mi.Array3f(sx * (d[0] / dz - ox / near), sy * (d[1] / dz - oy / near), 2.0)  # z' -1 -> 1 over one step
    span = dr.norm(step)
    return NdcRays(org, step / span, span, t_near, dz)


def world_t(rays: NdcRays, t: mi.Float, near: float) -> mi.Float:
    """World distances along the original rays of points at NDC distances t (Float (n_rays,), one per ray):
    the NDC fraction f = t / span of the way to infinity sits at reference depth near / (1 - f), i.e.
    t_near + near f / (1 - f) / dz world units along the ray."""
    f = dr.minimum(t / rays.span, 1.0 - 1e-4)
    return rays.t_near + near * f / ((1.0 - f) * rays.dz)


def ray_starts(ray: mi.UInt32, n_rays: int) -> mi.UInt32:
    """Index of the first sample of each sample's ray (UInt32 (n,)), for segmented sums."""
    counts = dr.zeros(mi.UInt32, n_rays)
    dr.scatter_reduce(dr.ReduceOp.Add, counts, 1, ray)
    return dr.gather(mi.UInt32, dr.prefix_sum(counts), ray)  # exclusive prefix sum: first index per ray


def sum_before(values: mi.Float, starts: mi.UInt32) -> mi.Float:
    """Per sample, the sum of ``values`` over the earlier samples of its ray (exclusive, differentiable)."""
    before = dr.prefix_sum(mi.Float64(values))  # exclusive, over the whole batch
    # mode=Local: the default backward (scatter) bakes the array size into the kernel, and this size
    # changes every step, which recompiled the kernel every step.
    return mi.Float(before - dr.gather(mi.Float64, before, starts, mode=dr.ReduceMode.Local))


def composite_weights(ray: mi.UInt32, tau: mi.Float, n_rays: int) -> mi.Float:
    """Compositing weights w_i = T_i (1 - exp(-tau_i)) of flat samples in ray order.

    ray: UInt32 (n,) ray index of each sample, non-decreasing; tau: Float (n,) optical depth of each
    sample's segment (density x step, >= 0). T_i = exp(-sum of tau over the earlier samples of its ray).
    """
    return dr.exp(-sum_before(tau, ray_starts(ray, n_rays))) * (1.0 - dr.exp(-tau))


def distortion(ray: mi.UInt32, t: mi.Float, w: mi.Float, step, n_rays: int) -> mi.Float:
    """Mean over rays of mip-NeRF 360's distortion loss, in the units of ``t``; ``step``: each sample's
    interval length, one float or a Float per sample.

    sum_ij w_i w_j |t_i - t_j| + 1/3 sum_i w_i^2 step_i, in O(n) with prefix sums (samples sorted by t
    within each ray): the double sum is 2 sum_i w_i (t_i W_i - U_i), W and U the sums of w and w t
    over the earlier samples. Small when each ray's weight sits in one short interval (a surface).
    """
    starts = ray_starts(ray, n_rays)
    pair = 2.0 * w * (t * sum_before(w, starts) - sum_before(w * t, starts))
    return dr.sum(pair + w * w * (step / 3.0)) / n_rays


def binary_entropy(opacity: mi.Float, eps: float = 1e-4) -> mi.Float:
    """Mean of -(a log a + (1 - a) log(1 - a)) over rays, a = opacity clipped to [eps, 1 - eps]: 0 for
    clear and opaque rays, largest for half-covered ones (a haze); its gradient vanishes at both ends."""
    a = dr.clip(opacity, eps, 1.0 - eps)
    return dr.mean(-(a * dr.log(a) + (1.0 - a) * dr.log(1.0 - a)))


def ray_sum(values, ray: mi.UInt32, n_rays: int):
    """Per-ray sums (n_rays,) of per-sample ``values`` (Float or Array3f), differentiable."""
    out = dr.zeros(type(values), n_rays)
    dr.scatter_reduce(dr.ReduceOp.Add, out, values, ray)
    return out


def softplus(x):
    """log(1 + exp(x)), stable for large |x| (Dr.Jit 1.5 has no log1p)."""
    return dr.maximum(x, 0.0) + dr.log(1.0 + dr.exp(-dr.abs(x)))


def sigmoid(x):
    """1 / (1 + exp(-x))."""
    return dr.rcp(1.0 + dr.exp(-x))
