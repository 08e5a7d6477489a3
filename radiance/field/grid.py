"""VoxelField: density and feature voxel grids over the scene box, decoded by a small MLP.

Grids are tensors (Z, Y, X, C) with values at cell centres, looked up trilinearly by points in the unit
cube of the box (Dr.Jit texture convention). Density is activated after interpolation,
sigma = softplus(raw + shift) * density_scale (1 / world unit), as in DVGO: interpolating the raw value
and then activating gives sharp surfaces inside a cell. ``shift`` makes an untrained grid almost empty
(opacity ``alpha_init`` per march step). Colour is shaded deferred, after SNeRG: the decoder runs once per
ray, on the ray's weight-averaged feature vector and PE(view direction), and its output shifts the colour
logits of every coloured sample of the ray (the first three feature channels): colour = sigmoid(logits +
shift), composited. One decoder pass per ray instead of one per sample (16-18 per ray on the 200-pixel
table, where the decoder was a quarter of a training step); each sample's colour stays in [0, 1], so a
haze cannot paint a colour an opaque surface would (an unbounded shift added to the composited colour let
half-covered rays fit the photos).
Rays stop where they turn opaque (early ray termination): a first pass of optical depths without
gradients finds where each ray's transmittance falls below 1e-4, and the samples behind are dropped
before the differentiable lookups, which record no cell for them.
The optimizer owns the parameters; ``load`` hands them to the field before each render. Lookups are
field.cells' trilinear blends of the flat grids; while training under an optimizer that updates the grids
sparsely (one with a ``touched`` record, train.optim.SparseAdam), they go through the cells the batch
touches (field.cells.TouchedCells), so gradients and updates never pass over the rest of the grid.

Background (cfg.outer_res > 0): space outside the box is contracted into a shell around it, as in
mip-NeRF 360 and DVGO v2 (x = (p - centre) / half-extent; where m = max|x_i| > 1, x -> (2 - 1/m) x / m, so
everything out to infinity lands in the shell between [-1, 1]^3 and [-2, 2]^3), and a coarse outer density + feature grid over
[-2, 2]^3 explains it, decoded by the same MLP. Rays sample it evenly in disparity (behind the box, from
its exit), so a floor, walls or a far room are modelled there instead of as floaters inside the box (the
fit's entropy term on each ray's box-only opacity clears the faint haze the box would otherwise keep). The
outer grid holds density per outer cell: a sample's optical depth is softplus(raw + outer_shift) x the
length of its interval in contracted space, in outer cells (_outer_span), so a wall is as opaque to a ray
that samples it sparsely as to one that samples it densely. Where the photos resolve the background finer
than its cells (cfg.outer_detail > 0), a detail grid of that many cells per axis adds to the first
DETAIL_CHANNELS features of each background sample (the colour logits): values in hashed rows
(field.cells.hashed_corners, at most DETAIL_SLOTS), so the finer cells cost memory only up to a bound; the
coarse grid still holds the density, the detail grid the texture of the floor and walls. Only a ray's
background samples of weight above DETAIL_WEIGHT look the detail grid up (render): the texture is where
the weight is, and the faint rest (73% of beer's background colour samples) would touch most of its cells.

Forward-facing captures (``ndc``, a frame.NdcSpace): the box is a box of normalized device coordinates
reaching from the near plane to infinity, so samples uniform in it are linear in disparity (as NeRF's
LLFF scenes); rays are converted on entry, depth is given back in world units, and the view direction
fed to the decoder stays the world one. It needs no background grid: NDC already reaches infinity.
"""

from __future__ import annotations

import math
from typing import Callable

import drjit as dr
import mitsuba as mi
import numpy as np
from scipy.ndimage import maximum_filter

from radiance.config import FieldConfig
from radiance.errors import InputError
from radiance.field.cells import Corners, TouchedCells, blend, corners, hashed_corners, owned
from radiance.field.encoding import positional_encoding
from radiance.field.mlp import MLP
from radiance.field.volume import (RayOutput, Samples, binary_entropy, composite_weights, distortion, march,
                                   march_unbounded, ndc_rays, ray_starts, ray_sum, sigmoid, softplus, sum_before,
                                   world_t)

MLP_KEY = "mlp.weights"
OUTER_SAMPLING = 2  # the background grid's sampling (state "outer_sampling"): 2, from the box's exit, per cell
MIN_SHADED_OPACITY = 1e-3  # a ray's mean feature vector divides by its opacity, at least this
# A ray's samples end where its transmittance falls below 1e-4 (the optical depth before a sample passes
# this): those behind weigh less than 1e-4 together, and their gradients as little
EARLY_STOP_DEPTH = -math.log(1e-4)
GRID_KEYS = ("density", "features", "outer_density", "outer_features", "outer_detail")  # updated sparsely
DETAIL_CHANNELS = 4  # the detail grid's channels: added to the colour logits and the first decoder feature
DETAIL_SLOTS = 1 << 23  # rows of the detail grid at most (128 MiB of values at 4 channels; 2^21 before 2026-12-18)
DETAIL_WEIGHT = 1e-2  # a ray's background samples above this weight add the detail grid's features


def grid_shape(box_min, box_max, res: int) -> tuple[int, int, int]:
    """(Z, Y, X) cell counts of cubic voxels with ``res`` cells along the box's longest axis."""
    extent = np.asarray(box_max, dtype=np.float64) - np.asarray(box_min, dtype=np.float64)
    dims = np.maximum(np.round(extent / extent.max() * res), 2).astype(int)
    return int(dims[2]), int(dims[1]), int(dims[0])


def resample(tensor: mi.TensorXf, shape: tuple[int, int, int], lo=(0.0, 0.0, 0.0), hi=(1.0, 1.0, 1.0)) -> mi.TensorXf:
    """Trilinear resampling of a (Z, Y, X, C) grid to ``shape`` (cell-centre aligned) over the sub-box
    [lo, hi] ((x, y, z) corners in the grid's unit cube; the whole grid by default)."""
    channels = tensor.shape[3]
    tex = mi.Texture3f(tensor, use_accel=False)
    z, y, x = [a + (np.arange(n) + 0.5) / n * (b - a) for n, a, b in zip(shape, lo[::-1], hi[::-1])]
    zz, yy, xx = np.meshgrid(z, y, x, indexing="ij")
    p = mi.Point3f(xx.ravel().astype(np.float32), yy.ravel().astype(np.float32), zz.ravel().astype(np.float32))
    values = tex.eval(p)
    flat = np.stack([np.asarray(v) for v in values], axis=-1)
    return mi.TensorXf(flat.reshape(*shape, channels).astype(np.float32))


class VoxelField:
    """Density grid (1 channel) + feature grid (C channels) + MLP colour decoder over a world box.

    box_min, box_max: (3,) corners of the modelled region: world space, or NDC when ``ndc`` is given.
    """

    def __init__(self, cfg: FieldConfig, box_min, box_max, seed: int = 0, step_ratio: float = 0.5,
                 weight_threshold: float = 1e-4, distortion_weight: float = 0.0, outer_near: float = 0.0,
                 ndc=None):
        if ndc is not None and cfg.outer_res > 0:
            raise ValueError("a field in normalized device coordinates has no background grid (outer_res 0)")
        if cfg.features < 3:
            raise ValueError(f"the feature grid needs at least 3 channels (the colour logits), not {cfg.features}")
        self.cfg = cfg
        self.ndc = ndc
        self.step_ratio = step_ratio  # march step, in voxels of the current grid
        self.weight_threshold = weight_threshold  # samples below it skip the colour MLP
        self.distortion_weight = distortion_weight  # > 0: render() also returns the distortion loss
        self.entropy_on = False  # True (GridModel's schedule): render() also returns the box opacity's entropy
        self.box_min = np.asarray(box_min, dtype=np.float64)
        self.box_max = np.asarray(box_max, dtype=np.float64)
        extent = float((self.box_max - self.box_min).max())
        self.density_scale = cfg.grid_res / extent  # sigma unit: per final voxel
        self.res = min(cfg.grid_res_start, cfg.grid_res)
        first_step = step_ratio * extent / self.res
        # An untrained sample has opacity alpha_init: softplus(shift) * density_scale * first_step = -log(1 - alpha_init)
        self.shift = math.log(math.expm1(-math.log(1 - cfg.alpha_init) / (self.density_scale * first_step)))
        self.mlp = MLP(cfg.features + 3 + 6 * cfg.view_freqs, cfg.hidden, cfg.layers, 3, seed=seed)
        self.mlp_weights = self.mlp.initial
        shape = self.shape
        self.occupancy = np.ones(shape, dtype=bool)
        self._occ_array = mi.Bool(self.occupancy.ravel())
        # background: outer grid over the contracted shell, sampled from the box's exit or, for a ray that
        # misses the box, from outer_near (world units) outwards
        self.outer = cfg.outer_res > 0
        self.outer_near = outer_near if outer_near > 0 else 0.05 * extent
        # an untrained outer sample of the typical length (the shell's thickness, 1, over outer_samples) has
        # opacity alpha_init
        self.outer_sample_cells = max(cfg.outer_res, 2) / (4.0 * cfg.outer_samples)
        self.outer_shift = math.log(math.expm1(-math.log(1 - cfg.alpha_init) / self.outer_sample_cells))
        outer_shape = (cfg.outer_res,) * 3 if self.outer else (2, 2, 2)
        self.outer_occupancy = np.ones(outer_shape, dtype=bool)
        self._outer_occ_array = mi.Bool(self.outer_occupancy.ravel())
        self.detail_res = max(cfg.outer_detail, 0) if self.outer else 0  # an old run's config: -1, none
        self.detail_slots = min(self.detail_res ** 3, DETAIL_SLOTS)
        self.params: dict = self.initial_params()  # the values rendered (load)
        self.touched: TouchedCells | None = None  # where a training render records the cells it looks up

    @property
    def shape(self) -> tuple[int, int, int]:
        return grid_shape(self.box_min, self.box_max, self.res)

    @property
    def grid_keys(self) -> tuple[str, ...]:
        """The names of the grids this field has (GRID_KEYS, less the background's when it has none)."""
        present = {"outer_density": self.outer, "outer_features": self.outer, "outer_detail": self.detail_res > 0}
        return tuple(key for key in GRID_KEYS if present.get(key, True))

    @property
    def center(self) -> np.ndarray:
        """(3,) world-space centre of the box (for an NDC box, the world point at its centre)."""
        mid = 0.5 * (self.box_min + self.box_max)
        return mid if self.ndc is None else self.ndc.to_world(mid[None])[0]

    @property
    def step(self) -> float:
        """March step (world units) at the current resolution, before step_ratio."""
        return float((self.box_max - self.box_min).max()) / self.res

    def initial_params(self) -> dict:
        """Parameters for the optimizer: density (Z, Y, X, 1), features (Z, Y, X, C), MLP weights; with a
        background grid also outer_density and outer_features (outer_res^3 cells) and, with its detail grid,
        outer_detail (detail_slots, DETAIL_CHANNELS)."""
        c = self.cfg.features
        params = {"density": dr.zeros(mi.TensorXf, (*self.shape, 1)),
                  "features": dr.zeros(mi.TensorXf, (*self.shape, c)), MLP_KEY: self.mlp.initial}
        if self.outer:
            n = self.cfg.outer_res
            params.update(outer_density=dr.zeros(mi.TensorXf, (n, n, n, 1)),
                          outer_features=dr.zeros(mi.TensorXf, (n, n, n, c)))
        if self.detail_res:
            params["outer_detail"] = dr.zeros(mi.TensorXf, (self.detail_slots, DETAIL_CHANNELS))
        return params

    def load(self, params) -> None:
        """Take the current parameter values (the optimizer, or a dict of arrays) for the next render. The
        field keeps the mapping, not the arrays: an optimizer updates its grids in place."""
        self.params = params
        self.mlp_weights = params[MLP_KEY]
        self.touched = getattr(params, "touched", None)

    def _lookup(self, key: str, c: Corners) -> list[mi.Float]:
        """Trilinear lookups of grid ``key`` at corners c: through the touched cells while training (the
        loaded optimizer records them and gradients are on), else straight from the grid."""
        grid = self.params[key]
        channels = grid.shape[-1]
        if self.touched is not None and dr.grad_enabled(self.mlp_weights):
            return self.touched.lookup(key, grid.array, channels, c)
        return blend(grid.array, channels, c)

    def upsampled(self, params, res: int, box=None) -> dict:
        """New density/feature tensors resampled to ``res`` cells on the longest axis (also sets self.res);
        with ``box`` ((3,) min and max corners inside the current box, world units) over that box, which
        becomes the field's (sigma keeps its unit: density_scale and shift do not change)."""
        lo, hi = np.zeros(3), np.ones(3)
        if box is not None:
            extent = self.box_max - self.box_min
            lo, hi = (np.asarray(box[0]) - self.box_min) / extent, (np.asarray(box[1]) - self.box_min) / extent
            self.box_min, self.box_max = np.asarray(box[0], np.float64), np.asarray(box[1], np.float64)
        self.res = res
        shape = self.shape
        out = {key: resample(params[key], shape, lo, hi) for key in ("density", "features")}
        self.occupancy = np.ones(shape, dtype=bool)
        self._occ_array = mi.Bool(self.occupancy.ravel())
        return out

    # ------------------------------------------------------------ lookups
    def unit(self, p: mi.Point3f) -> mi.Point3f:
        """World points -> the box's unit cube."""
        return (p - mi.Point3f(self.box_min)) / mi.Point3f(self.box_max - self.box_min)

    def outer_unit(self, p: mi.Point3f) -> mi.Point3f:
        """World points -> the outer grid's unit cube, through the contraction (see the module docstring)."""
        half = 0.5 * (self.box_max - self.box_min)
        x = (p - mi.Point3f(self.center)) / mi.Point3f(half)
        m = dr.maximum(dr.max(dr.abs(x)), 1.0)
        return ((2.0 - 1.0 / m) * x / m + 2.0) * 0.25

    def occupied(self, p: mi.Point3f) -> mi.Bool:
        """Occupancy-grid test of world points (nearest cell)."""
        return _occupied(self._occ_array, self.shape, self.unit(p))

    def occupied_outer(self, p: mi.Point3f) -> mi.Bool:
        """Outer occupancy-grid test of world points outside the box."""
        return _occupied(self._outer_occ_array, self.outer_occupancy.shape, self.outer_unit(p))

    def sigma(self, p: mi.Point3f) -> mi.Float:
        """Density (1 / world unit) at world points."""
        raw = self._lookup("density", corners(self.unit(p), self.shape))[0]
        return softplus(raw + self.shift) * self.density_scale

    def outer_tau(self, p: mi.Point3f) -> mi.Float:
        """The outer grid's density at world points p (outside the box): optical depth per outer cell of
        contracted length (_outer_span)."""
        raw = self._lookup("outer_density", corners(self.outer_unit(p), self.outer_occupancy.shape))[0]
        return softplus(raw + self.outer_shift)

    def features(self, p: mi.Point3f, outer: mi.Bool | None = None, fine: mi.Bool | None = None) -> list[mi.Float]:
        """The feature vectors (C Floats) at world points; ``outer`` marks points whose features come from
        the outer grid (by_region: each grid is looked up at its own points only), ``fine`` the background
        points that add the detail grid's (None: all of them)."""
        def far(q, idx):
            return self._outer_features(q, None if fine is None else dr.gather(mi.Bool, fine, idx))

        return by_region(outer, p, lambda q, _: self._lookup("features", corners(self.unit(q), self.shape)), far)

    def _outer_features(self, p: mi.Point3f, fine: mi.Bool | None = None) -> list[mi.Float]:
        """The feature vectors at background points: the outer grid's, plus the detail grid's in the first
        DETAIL_CHANNELS where there is one, at the points ``fine`` marks (None: all)."""
        u = self.outer_unit(p)
        feats = self._lookup("outer_features", corners(u, self.outer_occupancy.shape))
        if not self.detail_res:
            return feats
        if fine is None:
            detail = self._lookup("outer_detail", hashed_corners(u, self.detail_res, self.detail_slots))
        else:  # looked up at the marked points alone, zero elsewhere
            idx = dr.compress(fine)
            at = hashed_corners(dr.gather(mi.Point3f, u, idx), self.detail_res, self.detail_slots)
            detail = [dr.zeros(mi.Float, dr.width(p)) for _ in range(DETAIL_CHANNELS)]
            if dr.width(idx):
                for d, v in zip(detail, self._lookup("outer_detail", at)):
                    dr.scatter(d, v, idx)
        return [f + e for f, e in zip(feats, detail)] + feats[len(detail):]

    def color(self, p: mi.Point3f, d: mi.Array3f, outer: mi.Bool | None = None) -> mi.Array3f:
        """Colour (sRGB-encoded, [0, 1]) at world points seen along unit directions d, as an opaque surface
        there renders it (one sample of weight 1, see render); ``outer`` marks points decoded from the outer
        grid's features."""
        feats = self.features(p, outer)
        return sigmoid(mi.Array3f(feats[0], feats[1], feats[2]) + self.shading(feats, d))

    def shading(self, feats: list[mi.Float], d: mi.Array3f) -> mi.Array3f:
        """The view-dependent shift of the colour logits: the decoder on feature vectors (C Floats, one per
        ray or point) and the positional encoding of unit view directions d."""
        view = positional_encoding([d.x, d.y, d.z], self.cfg.view_freqs, interleaved=True)
        out = self.mlp(self.mlp_weights, [*feats, *view])
        return mi.Array3f(out[0], out[1], out[2])

    # ------------------------------------------------------------ occupancy
    def cell_alpha(self, params) -> np.ndarray:
        """(Z, Y, X) opacity of one march step at each cell centre of the density grid."""
        x = np.asarray(params["density"])[..., 0] + self.shift
        sigma = (np.maximum(x, 0) + np.log1p(np.exp(-np.abs(x)))) * self.density_scale
        return 1.0 - np.exp(-sigma * self.step * self.step_ratio)

    def update_occupancy(self, params, threshold: float) -> float:
        """Refresh the occupancy grid from the density grid's values at cell centres.

        A cell is occupied when the per-step opacity in it or a neighbour (3x3x3 max filter: trilinear
        lookups reach one cell out) reaches ``threshold``. Returns the occupied fraction.
        """
        self.occupancy = maximum_filter(self.cell_alpha(params), size=3, mode="nearest") >= threshold
        if not self.occupancy.any():  # an untrained (empty) grid: keep marching everywhere
            self.occupancy[:] = True
        self._occ_array = mi.Bool(self.occupancy.ravel())
        if self.outer:
            x = np.asarray(params["outer_density"])[..., 0] + self.outer_shift
            alpha = 1.0 - np.exp(-(np.maximum(x, 0) + np.log1p(np.exp(-np.abs(x)))) * self.outer_sample_cells)
            self.outer_occupancy = maximum_filter(alpha, size=3, mode="nearest") >= threshold
            if not self.outer_occupancy.any():
                self.outer_occupancy[:] = True
            self._outer_occ_array = mi.Bool(self.outer_occupancy.ravel())
        return float(self.occupancy.mean())

    # ------------------------------------------------------------ rendering
    def render(self, origins: mi.Array3f, dirs: mi.Array3f, jitter: mi.Float, background: mi.Array3f) -> RayOutput:
        """Render n_rays rays: march the occupied cells, composite, decode colour where it matters.

        background: Array3f of width 1 (or n_rays), the colour behind the box.
        origins, dirs: world space (an NDC field converts them itself).
        """
        n_rays = dr.width(origins)
        view_dirs = dirs
        if self.ndc is not None:
            nd = ndc_rays(self.ndc, origins, dirs)
            origins, dirs = nd.origins, nd.dirs
        s, p, tau, w = self.march_weights(origins, dirs, jitter)
        n_density = dr.width(s.ray)
        if n_density == 0:
            zero = dr.zeros(mi.Float, n_rays)
            return RayOutput(rgb=mi.Array3f(background) + mi.Array3f(zero), opacity=zero, depth=zero,
                             n_density=0, n_color=0)
        opacity = ray_sum(w, s.ray, n_rays)
        depth = ray_sum(w * s.t, s.ray, n_rays)
        if self.ndc is not None:  # the mean NDC distance, in world units (a mean of world t would let the
            # faint samples near infinity dominate)
            mean_t = depth / dr.maximum(opacity, 1e-6)
            depth = opacity * world_t(nd, mean_t, self.ndc.near)
        # Only samples that contribute are coloured: compact them. The decoder runs once per ray, on the
        # ray's mean feature vector (deferred shading); its output shifts each sample's colour logits.
        sel = dr.compress(dr.detach(w) > self.weight_threshold)
        n_color = dr.width(sel)
        rgb = dr.zeros(mi.Array3f, n_rays)
        if n_color:
            ray_c = dr.gather(mi.UInt32, s.ray, sel)
            outer = dr.gather(mi.Bool, s.outer, sel) if self.outer else None
            w_c = dr.gather(mi.Float, w, sel, mode=dr.ReduceMode.Local)  # Local: see render.sum_before
            feats = self.features(dr.gather(mi.Array3f, p, sel), outer, dr.detach(w_c) > DETAIL_WEIGHT)
            dr.eval(feats, w_c)  # once, not in each sum's kernel
            norm = dr.rcp(dr.maximum(opacity, MIN_SHADED_OPACITY))
            shift = self.shading([ray_sum(w_c * f, ray_c, n_rays) * norm for f in feats], view_dirs)
            logits = mi.Array3f(feats[0], feats[1], feats[2]) + dr.gather(mi.Array3f, shift, ray_c)
            rgb = ray_sum(w_c * sigmoid(logits), ray_c, n_rays)
        rgb = rgb + (1.0 - opacity) * background
        spread = entropy = None
        if self.distortion_weight > 0 and dr.grad_enabled(w):
            diag = float(np.linalg.norm(self.box_max - self.box_min))
            spread = self._distortion(s, w, self.step * self.step_ratio, diag, n_rays)
        if self.entropy_on and dr.grad_enabled(w):  # the box's own opacity: background samples left out
            box_tau = ray_sum(dr.select(s.outer, 0.0, tau) if self.outer else tau, s.ray, n_rays)
            entropy = binary_entropy(1.0 - dr.exp(-box_tau))
        return RayOutput(rgb=rgb, opacity=opacity, depth=depth, n_density=n_density, n_color=n_color,
                         distortion=spread, entropy=entropy)

    def march_weights(self, origins: mi.Array3f, dirs: mi.Array3f, jitter: mi.Float, stop_early: bool = True) -> tuple:
        """The samples along rays (in the field's own space: world, or NDC rays already converted), kept
        where the occupancy grids say and, with ``stop_early``, in front of where each ray turns opaque
        (_until_opaque), with their points, optical depths and compositing weights (the last two
        evaluated); (empty Samples, None, None, None) when no sample is kept."""
        step = self.step * self.step_ratio
        max_samples = int(math.ceil(float(np.linalg.norm(self.box_max - self.box_min)) / step)) + 1
        if self.outer:
            s = march_unbounded(origins, dirs, self.box_min, self.box_max, step, max_samples, self.cfg.outer_samples,
                                self.outer_near, jitter, self.occupied, self.occupied_outer)
        else:
            s = march(origins, dirs, self.box_min, self.box_max, step, max_samples, jitter, self.occupied)
        if dr.width(s.ray) == 0:
            return s, None, None, None
        first = None
        if stop_early:
            s, first = self._until_opaque(s, origins, dirs, step)
        d = dr.gather(mi.Array3f, dirs, s.ray)
        p = dr.gather(mi.Array3f, origins, s.ray) + s.t * d
        if first is not None and not self._differentiable():  # the first pass's depths are the ones wanted
            tau = first
        else:
            tau = self._optical_depth(s, p, dr.gather(mi.Array3f, origins, s.ray), d, step)
        dr.eval(tau)  # once: each kernel that reads it would otherwise repeat the lookups
        w = composite_weights(s.ray, tau, dr.width(origins))
        dr.eval(w)
        return s, p, tau, w

    def _until_opaque(self, s: Samples, origins: mi.Array3f, dirs: mi.Array3f, step: float) -> tuple:
        """(Samples, Float): the samples in front of where their ray's optical depth reaches EARLY_STOP_DEPTH
        (early ray termination), found by a first pass of optical depths without gradients (no cells
        recorded), and their optical depths from that pass. The samples kept are the same front parts of
        the same rays, so their weights do not change. On the 200-pixel table this drops 31% of the
        samples, on beer 8%."""
        with dr.suspend_grad():
            o, d = dr.gather(mi.Array3f, origins, s.ray), dr.gather(mi.Array3f, dirs, s.ray)
            tau = self._optical_depth(s, o + s.t * d, o, d, step)
            keep = dr.compress(sum_before(tau, ray_starts(s.ray, dr.width(origins))) < EARLY_STOP_DEPTH)
        if dr.width(keep) == dr.width(s.ray):
            return s, tau
        kept = Samples(*(None if a is None else dr.gather(type(a), a, keep) for a in (s.ray, s.t, s.outer, s.spacing)))
        return kept, dr.gather(mi.Float, tau, keep)

    def _differentiable(self) -> bool:
        """Whether a render now builds gradients: the decoder's weights or a grid have them on (a training
        step, or a test's dense grid); never inside dr.suspend_grad (render.image)."""
        return any(dr.grad_enabled(self.params[key]) for key in (MLP_KEY, *self.grid_keys) if key in self.params)

    def _optical_depth(self, s, p: mi.Point3f, o: mi.Array3f, d: mi.Array3f, step: float) -> mi.Float:
        """Optical depth of each sample (at points p, on rays o + t d): density x step in the box, the outer
        density x the interval's contracted length (_outer_span) beyond it."""
        tau = by_region(s.outer, p, lambda q, _: [self.sigma(q) * step], lambda q, _: [self.outer_tau(q)])[0]
        return dr.select(s.outer, tau * self._outer_span(o, d, s), tau) if self.outer else tau

    def _outer_span(self, o: mi.Array3f, d: mi.Array3f, s) -> mi.Float:
        """The contracted length, in outer cells, of each outer sample's interval (half a disparity step
        either side of it); o, d: each sample's ray."""
        disparity = dr.rcp(s.t)
        t_a = dr.rcp(disparity + 0.5 * s.spacing)
        t_b = dr.rcp(dr.maximum(disparity - 0.5 * s.spacing, 0.01 * s.spacing))
        ends = self.outer_unit(o + t_b * d) - self.outer_unit(o + t_a * d)
        return self.cfg.outer_res * dr.norm(ends)

    def _distortion(self, s, w: mi.Float, step: float, diag: float, n_rays: int) -> mi.Float:
        """Distortion loss on a normalised distance: t / diag in the box alone; with the background grid
        mip-NeRF 360's s = 1 - outer_near / t (0 at outer_near, 1 at infinity), where a background sample
        spans outer_near x its disparity step and a box sample step * ds/dt."""
        if not self.outer:
            return distortion(s.ray, s.t / diag, w, step / diag, n_rays)
        t = dr.maximum(s.t, 1e-3 * self.outer_near)
        interval = dr.select(s.outer, self.outer_near * s.spacing, step * self.outer_near / dr.square(t))
        return distortion(s.ray, 1.0 - self.outer_near / t, w, interval, n_rays)

    def tv_loss(self, params) -> mi.Float:
        """Total variation of the density grid: the mean over cells and axes of the squared difference to
        the next cell. In a training step, the cells the step looked up (field.cells) against their six
        neighbours instead, which pulls each of them as the whole sum would, and visits no other cell."""
        z, y, x = self.shape
        flat = params["density"].array
        touched = self.touched.by_key.get("density") if self.touched is not None else None
        if touched is None:
            idx, values, sides, valid = dr.arange(mi.UInt32, z * y * x), flat, (1,), True
        else:
            idx, values, sides = touched.cells, touched.values, (1, -1)
            valid = dr.arange(mi.UInt32, dr.width(idx)) < dr.opaque(mi.UInt32, touched.count)
        ix, iy, iz = idx % x, (idx // x) % y, idx // (x * y)
        total = mi.Float(0.0)
        for offset, i, n in ((1, ix, x), (x, iy, y), (x * y, iz, z)):
            for side in sides:
                inside = valid & (i + 1 < n if side > 0 else i > 0)
                other = dr.gather(mi.Float, flat, mi.UInt32(mi.Int32(idx) + side * offset), inside)
                total += dr.sum(dr.select(inside, dr.square(other - values), 0.0))
        return total / (3 * z * y * x)

    # ------------------------------------------------------------ checkpoints
    def state(self, params) -> dict[str, np.ndarray]:
        """Plain arrays that rebuild this field (for npz checkpoints)."""
        return {"density": np.asarray(params["density"]), "features": np.asarray(params["features"]),
                "mlp": np.asarray(params[MLP_KEY]), "res": np.array(self.res),
                "occupancy": self.occupancy, **self._outer_state(params)}

    def _outer_state(self, params) -> dict[str, np.ndarray]:
        if not self.outer:
            return {}
        out = {"outer_density": np.asarray(params["outer_density"]),
               "outer_features": np.asarray(params["outer_features"]), "outer_occupancy": self.outer_occupancy,
               "outer_sampling": np.array(OUTER_SAMPLING)}
        if self.detail_res:
            out["outer_detail"] = np.asarray(params["outer_detail"])
        return out

    def params_from_state(self, state: dict) -> dict:
        """Parameters (for the optimizer) from ``state``'s arrays; also restores res and occupancy."""
        self.res = int(state["res"])
        if tuple(state["density"].shape[:3]) != self.shape:
            raise ValueError(f"density grid {state['density'].shape} does not match resolution {self.res}")
        self.occupancy = np.asarray(state["occupancy"], dtype=bool)
        self._occ_array = mi.Bool(self.occupancy.ravel())
        current = self.mlp.initial
        weights = type(current)(state["mlp"].astype(np.float32))
        if dr.width(weights) != dr.width(current):
            raise ValueError(f"MLP has {dr.width(weights)} weights, the config needs {dr.width(current)}")
        params = {"density": owned_tensor(state["density"]), "features": owned_tensor(state["features"]),
                  MLP_KEY: weights}
        if self.outer:
            if "outer_density" not in state:
                raise ValueError("the checkpoint has no background grid, the config asks for one")
            if int(state.get("outer_sampling", 1)) != OUTER_SAMPLING:
                raise InputError("its background grid was fitted by an earlier radiance, which sampled it from "
                                 "the near plane with one optical depth per sample; it would render wrongly: "
                                 "fit the run again")
            self.outer_occupancy = np.asarray(state["outer_occupancy"], dtype=bool)
            self._outer_occ_array = mi.Bool(self.outer_occupancy.ravel())
            params.update(outer_density=owned_tensor(state["outer_density"]),
                          outer_features=owned_tensor(state["outer_features"]))
        if self.detail_res:  # its rows are the checkpoint's (fewer where it was fitted with fewer DETAIL_SLOTS)
            detail = state.get("outer_detail")
            rows = 0 if detail is None else detail.shape[0]
            if detail is None or detail.shape[1:] != (DETAIL_CHANNELS,) or not 0 < rows <= self.detail_res ** 3:
                have = "none" if detail is None else f"{detail.shape[0]} rows"
                raise InputError(f"the checkpoint's background detail grid ({have}) is not the one "
                                 f"--outer-detail {self.detail_res} asks for; resume with the --outer-detail "
                                 f"it was fitted with (0: none)")
            self.detail_slots = rows
            params["outer_detail"] = owned_tensor(detail)
        return params


def owned_tensor(array: np.ndarray) -> mi.TensorXf:
    """A float32 tensor of ``array`` in memory of Dr.Jit's own (field.cells.owned: fast packet lookups)."""
    return mi.TensorXf(owned(mi.Float(np.ascontiguousarray(array, dtype=np.float32).ravel())), array.shape)


def by_region(outer: mi.Bool | None, p: mi.Point3f, inner: Callable, far: Callable) -> list[mi.Float]:
    """inner(points, idx) at the points inside the box and far(points, idx) at the background ones
    (``outer``; None: all inside; idx: their indices in p), each a list of Floats, merged back in the
    points' order. Each side runs on its own points only (compressed): looking every point up in both
    grids and selecting would double the lookups and record cells a point never reads."""
    if outer is None:
        return inner(p, dr.arange(mi.UInt32, dr.width(p)))
    merged = None
    for idx, values_at in ((dr.compress(~outer), inner), (dr.compress(outer), far)):
        if dr.width(idx) == 0:
            continue
        values = values_at(dr.gather(type(p), p, idx), idx)
        if merged is None:
            merged = [dr.zeros(mi.Float, dr.width(p)) for _ in values]
        for m, v in zip(merged, values):
            dr.scatter(m, v, idx)
    return merged


def _occupied(occ: mi.Bool, shape: tuple[int, int, int], u: mi.Point3f) -> mi.Bool:
    """Nearest-cell lookup of a flat (Z, Y, X) occupancy array at unit-cube points u."""
    z, y, x = shape
    ix = mi.UInt32(dr.clip(mi.Int32(u.x * x), 0, x - 1))
    iy = mi.UInt32(dr.clip(mi.Int32(u.y * y), 0, y - 1))
    iz = mi.UInt32(dr.clip(mi.Int32(u.z * z), 0, z - 1))
    return dr.gather(mi.Bool, occ, (iz * y + iy) * x + ix)
