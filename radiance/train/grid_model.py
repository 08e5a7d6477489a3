"""GridModel: the voxel grid (VoxelField) and how it is fitted.

Where the grid goes: the scene box (world), or for a forward-facing capture the NDC box of the photos'
views (uses_ndc); a background grid beyond the box for photos of a real place (outer_resolution), with a
colour detail grid finer than it (detail_resolution). How big:
one voxel per pixel footprint unless the config says (auto_grid_res). While fitting: the grid grows from
grid_res_start to grid_res in geometric steps (resolution_schedule), the occupancy grid is refreshed every
occupancy_every steps after occupancy_start epochs, the box-entropy term is switched on after entropy_start
of the run or entropy_epochs, whichever comes first, and TV, distortion and entropy terms join the colour
loss. At the first growth, a world box without a background grid shrinks to the cells the coarse grid
found occupied, with a margin (shrunk_box), so the finer grids spend their cells on the object; the
checkpoints' geometry records the box chosen.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from radiance import frame
from radiance.config import AUTO_DISTORTION, AUTO_ENTROPY, AUTO_GRID_RES_MAX, AUTO_START_FRACTION, RunConfig
from radiance.errors import InputError
from radiance.field.grid import GRID_KEYS, MLP_KEY, VoxelField
from radiance.train.model import Steps, decay_scale
from radiance.train.scene import Scene, scene_box

SHRINK_ALPHA = 0.05  # per-step opacity from which a coarse cell counts as the object's when the box shrinks
SHRINK_MARGIN = 0.1  # of the occupied region's longest side, added on every side (plus two coarse cells)
SHRINK_MIN_GAIN = 0.9  # shrink only when the longest side becomes at most this fraction of the box's
# The background grid's cells per axis: on the 100-px room 64 beat 48 and 128 (finer cells fit the photos, not
# the room); on the 500-px arc 96 reached 24.09 dB held out against 64's 23.81 (the walls' depth finer).
OUTER_RES, OUTER_RES_FINE, OUTER_FINE_PX = 64, 96, 200
# The background detail grid: OUTER_RES cells per axis times a factor, 2 for photos up to 125 px along their
# long side, then one more per DETAIL_PX_PER_FACTOR pixels, at most MAX_DETAIL_FACTOR (the background grid's
# 64^3 cells span 2.5 pixels on the room's walls at 100 px, 13.4 at 500 px: benchmarks/background_footprint.py;
# at 500 px 384 scored as 256 did), and at least MIN_DETAIL_FACTOR times the background grid's.
DETAIL_PX_PER_FACTOR = 50
MIN_DETAIL_FACTOR, MAX_DETAIL_FACTOR = 2, 4


def outer_resolution(cfg: RunConfig, scene: Scene) -> int:
    """Cells per axis of the background grid: cfg.field.outer_res, or for -1 (auto) 0 when the scene has a
    known background colour (synth renders), else (photos of a real place) OUTER_RES, or OUTER_RES_FINE for
    photos longer than OUTER_FINE_PX on their long side."""
    if cfg.field.outer_res >= 0:
        return cfg.field.outer_res
    if scene.background is not None:
        return 0
    return OUTER_RES_FINE if long_side(scene) > OUTER_FINE_PX else OUTER_RES


def long_side(scene: Scene) -> float:
    """The photos' median long side in pixels."""
    return float(np.median([max(c.width, c.height) for c in scene.cameras]))


def detail_resolution(cfg: RunConfig, scene: Scene, outer_res: int) -> int:
    """Cells per axis of the background's detail grid: cfg.field.outer_detail, or for -1 (auto) OUTER_RES
    times the photos' long side over DETAIL_PX_PER_FACTOR, rounded, within [MIN_DETAIL_FACTOR,
    MAX_DETAIL_FACTOR], and at least MIN_DETAIL_FACTOR x outer_res; none without a background grid
    (InputError where one was asked for)."""
    if outer_res <= 0:
        if cfg.field.outer_detail > 0:
            raise InputError("--outer-detail adds to the background grid, and this fit has none (--outer-res 0, "
                             "a known background colour, or an NDC grid); give --outer-res N too, or drop it")
        return 0
    if cfg.field.outer_detail >= 0:
        return cfg.field.outer_detail
    factor = int(np.clip(math.floor(long_side(scene) / DETAIL_PX_PER_FACTOR + 0.5), MIN_DETAIL_FACTOR,
                         MAX_DETAIL_FACTOR))
    return max(OUTER_RES * factor, MIN_DETAIL_FACTOR * outer_res)


def uses_ndc(cfg: RunConfig, scene: Scene) -> bool:
    """Whether the voxel grid lives in normalized device coordinates: cfg.field.ndc "on" or "off", or for
    "auto" when the capture is forward-facing (scene.frame) and has near/far bounds. InputError for "on"
    without bounds or an unknown value."""
    choice = cfg.field.ndc
    if choice not in ("auto", "on", "off"):
        raise InputError(f"unknown ndc setting {choice!r}; use auto, on or off")
    if choice == "on" and scene.bounds is None:
        raise InputError(f"{scene.root}: --ndc on needs near/far bounds (poses_bounds.npy, a COLMAP model or "
                         "a synth dataset); use --ndc off")
    if choice == "auto":
        return scene.frame is not None and scene.frame.forward_facing and scene.bounds is not None
    return choice == "on"


def grid_box(cfg: RunConfig, scene: Scene):
    """(box_min (3,), box_max (3,), NdcSpace or None) of the voxel grid: the scene box (world), or for an NDC
    grid (uses_ndc) the NDC box of the photos' views."""
    if not uses_ndc(cfg, scene):
        return (*scene_box(scene), None)
    space = frame.ndc_space(scene.cameras, scene.bounds)
    box = frame.ndc_box(space, scene.cameras)
    return box[0], box[1], space


def auto_grid_res(scene: Scene, box_min, box_max, space) -> int:
    """Voxels along the grid box's longest side so that one voxel spans one pixel footprint at the object
    (the median camera distance to the box centre over fx; for an NDC box, 2 / width: a pixel's NDC size),
    at most AUTO_GRID_RES_MAX and at least 16. Finer voxels than pixels only add unconstrained cells."""
    extent = float(np.max(np.asarray(box_max) - np.asarray(box_min)))
    if space is not None:
        footprint = 2.0 / float(np.median([c.width for c in scene.cameras]))
    else:
        centre = 0.5 * (np.asarray(box_min) + np.asarray(box_max))
        footprint = float(np.median([np.linalg.norm(c.center - centre) / c.fx for c in scene.cameras]))
    return int(np.clip(round(extent / footprint), 16, AUTO_GRID_RES_MAX))


def shrunk_box(field: VoxelField, params) -> tuple[np.ndarray, np.ndarray] | None:
    """(box_min, box_max) (3,) around the cells whose step opacity reaches SHRINK_ALPHA, widened by
    SHRINK_MARGIN and two cells and kept inside the field's box; None when nothing is occupied or the
    box would not get noticeably smaller (SHRINK_MIN_GAIN)."""
    occupied = field.cell_alpha(params) >= SHRINK_ALPHA
    if not occupied.any():
        return None
    cells = np.array(occupied.shape[::-1], dtype=np.float64)  # (X, Y, Z)
    cell = (field.box_max - field.box_min) / cells
    hit = np.nonzero(occupied)[::-1]  # x, y, z indices
    lo = field.box_min + np.array([h.min() for h in hit]) * cell
    hi = field.box_min + (np.array([h.max() for h in hit]) + 1) * cell
    pad = SHRINK_MARGIN * float((hi - lo).max()) + 2 * float(cell.max())
    lo, hi = np.maximum(lo - pad, field.box_min), np.minimum(hi + pad, field.box_max)
    if (hi - lo).max() > SHRINK_MIN_GAIN * (field.box_max - field.box_min).max():
        return None
    return lo, hi


def resolution_schedule(cfg: RunConfig, steps_per_epoch: int) -> dict[int, int]:
    """Step -> grid resolution to switch to: geometric steps from grid_res_start to grid_res."""
    f = cfg.field
    start = min(f.grid_res_start, f.grid_res)
    events = sorted(cfg.fit.upsample_epochs) if start < f.grid_res else []
    out = {}
    for i, epoch in enumerate(events, start=1):
        res = round(start * (f.grid_res / start) ** (i / len(events)))
        out[max(1, round(epoch * steps_per_epoch))] = res
    return out


class GridModel:
    """A VoxelField and its training rules (see the module docstring)."""

    sparse_keys = GRID_KEYS  # updated only where a batch looks them up (train.optim.SparseAdam)

    def __init__(self, cfg: RunConfig, field: VoxelField):
        self.cfg = cfg
        self.field = field

    @staticmethod
    def resolve_config(cfg: RunConfig, scene: Scene) -> RunConfig:
        """cfg with its automatic settings replaced by numbers for this scene, so the saved config repeats
        the run: grid resolutions 0 (auto_grid_res; the start AUTO_START_FRACTION of the end), the background
        detail grid's -1 (detail_resolution), distortion and entropy weights -1 (AUTO_DISTORTION and
        AUTO_ENTROPY with a background grid, else 0)."""
        f, fc = cfg.field, cfg.fit
        if (f.grid_res and f.grid_res_start and f.outer_detail >= 0 and fc.distortion_weight >= 0
                and fc.entropy_weight >= 0):
            return cfg
        outer_res = 0 if uses_ndc(cfg, scene) else outer_resolution(cfg, scene)
        background = outer_res > 0
        if fc.distortion_weight < 0 or fc.entropy_weight < 0:
            if fc.distortion_weight < 0:
                fc = replace(fc, distortion_weight=AUTO_DISTORTION if background else 0.0)
            if fc.entropy_weight < 0:
                fc = replace(fc, entropy_weight=AUTO_ENTROPY if background else 0.0)
        res = f.grid_res or auto_grid_res(scene, *grid_box(cfg, scene))
        start = f.grid_res_start or max(8, round(AUTO_START_FRACTION * res))
        detail = detail_resolution(cfg, scene, outer_res)
        return replace(cfg, field=replace(f, grid_res=res, grid_res_start=start, outer_detail=detail), fit=fc)

    @classmethod
    def build(cls, cfg: RunConfig, scene: Scene) -> GridModel:
        """The grid over the scene box, or for a grid in normalized device coordinates (uses_ndc) over the
        NDC box of the photos' views, with no background grid."""
        cfg = cls.resolve_config(cfg, scene)
        box_min, box_max, space = grid_box(cfg, scene)
        near = 0.5 * float(np.min(scene.bounds[:, 0])) if scene.bounds is not None else 0.0
        outer_res = outer_resolution(cfg, scene)
        if space is not None:
            if cfg.field.outer_res > 0:
                raise InputError("--outer-res needs a world-box fit: an NDC grid already reaches infinity "
                                 "(or --ndc off)")
            outer_res = 0
        return cls._over(cfg, box_min, box_max, space, near, outer_res)

    @classmethod
    def from_geometry(cls, cfg: RunConfig, geometry: dict[str, np.ndarray]) -> GridModel:
        """The grid that geometry() described."""
        space = None
        if "ndc.ref_from_world" in geometry:
            space = frame.NdcSpace(np.asarray(geometry["ndc.ref_from_world"], np.float64),
                                   float(geometry["ndc.near"]), tuple(float(s) for s in geometry["ndc.scale"]))
        model = cls._over(cfg, geometry["box_min"], geometry["box_max"], space, float(geometry["outer_near"]),
                          int(geometry["outer_res"]))
        if "density_scale" in geometry:  # a shrunk box: sigma keeps the unit of the box it started in
            model.field.density_scale = float(geometry["density_scale"])
            model.field.shift = float(geometry["shift"])
        return model

    @classmethod
    def _over(cls, cfg: RunConfig, box_min, box_max, space, outer_near: float, outer_res: int) -> GridModel:
        fc = cfg.fit
        field = VoxelField(replace(cfg.field, outer_res=outer_res), box_min, box_max, seed=fc.seed,
                           step_ratio=fc.step_ratio, weight_threshold=fc.weight_threshold,
                           distortion_weight=fc.distortion_weight, outer_near=outer_near, ndc=space)
        return cls(cfg, field)

    def geometry(self) -> dict[str, np.ndarray]:
        """Box corners (world, or NDC), the density's unit (density_scale, shift: see VoxelField), the
        background grid's cells per axis and near distance (world), and the NDC space (reference pose, near
        plane, scale) when there is one."""
        f = self.field
        out = {"box_min": f.box_min, "box_max": f.box_max, "outer_res": np.array(f.cfg.outer_res),
               "outer_near": np.array(f.outer_near), "density_scale": np.array(f.density_scale),
               "shift": np.array(f.shift)}
        if f.ndc is not None:
            out.update({"ndc.ref_from_world": np.asarray(f.ndc.ref_from_world, np.float64),
                        "ndc.near": np.array(f.ndc.near), "ndc.scale": np.array(f.ndc.scale, np.float64)})
        return out

    @property
    def base_lr(self) -> float:
        return self.cfg.fit.lr_mlp

    def learning_rates(self, progress: float) -> dict[str, float]:
        """cfg.fit.lr_grid for the box's grids, lr_background for the background's and lr_mlp for the
        decoder, all decayed (decay_scale)."""
        fc, scale = self.cfg.fit, decay_scale(self.cfg.fit, progress)
        rates = {key: (fc.lr_background if key.startswith("outer_") else fc.lr_grid) * scale
                 for key in self.field.grid_keys}
        rates[MLP_KEY] = self.base_lr * scale
        return rates

    def total_loss(self, loss, out, params, colour_error):
        """Plus the distortion, box-entropy and TV terms, each where its weight (and output) is on."""
        fc = self.cfg.fit
        if fc.distortion_weight > 0 and out.distortion is not None:
            loss = loss + fc.distortion_weight * out.distortion
        if out.entropy is not None:
            loss = loss + fc.entropy_weight * out.entropy
        if fc.tv_weight > 0:
            loss = loss + fc.tv_weight * self.field.tv_loss(params)
        return loss

    def before_step(self, opt, step: int, steps: Steps) -> None:
        """Grow the grid where resolution_schedule says (Adam's moments of the resized grids restart), at
        the first growth over the shrunk box when there is one (can_shrink), and switch the entropy term on
        from entropy_start of the run or entropy_epochs, whichever comes first."""
        schedule = resolution_schedule(self.cfg, steps.per_epoch)
        res = schedule.get(step)
        if res is not None and res != self.field.res:
            box = shrunk_box(self.field, opt) if self.can_shrink and step == min(schedule) else None
            for key, value in self.field.upsampled(opt, res, box).items():
                opt[key] = value
            if box is not None:  # recorded in the config the fit saves (config.json)
                chosen = tuple(float(v) for v in (*box[0], *box[1]))
                self.cfg = replace(self.cfg, field=replace(self.cfg.field, box=chosen))
        fc = self.cfg.fit
        start = min(fc.entropy_start * steps.total, fc.entropy_epochs * steps.per_epoch)
        self.field.entropy_on = fc.entropy_weight > 0 and step >= start

    def after_step(self, opt, step: int, steps: Steps) -> None:
        """Refresh the occupancy grid every occupancy_every steps from occupancy_start epochs on."""
        fc = self.cfg.fit
        if step >= fc.occupancy_start * steps.per_epoch and step % fc.occupancy_every == 0:
            self.field.update_occupancy(opt, fc.occupancy_threshold)

    @property
    def can_shrink(self) -> bool:
        """Whether the box may shrink to the object: a world box with nothing modelled beyond it."""
        return self.field.ndc is None and not self.field.outer

    @property
    def grid_res(self) -> int:
        return self.field.res

    @property
    def label(self) -> str:
        return f"grid {self.field.res}"
