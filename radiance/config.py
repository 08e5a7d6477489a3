"""RunConfig: every setting of a fit, as plain dataclasses (two levels deep), saved as JSON with each run.

Each field is declared with ``setting`` (it has a command-line flag: help, parser, model, resume rule in
its metadata; radiance.settings) or ``internal`` (set by presets and by the fit when it resolves an
automatic value, never a flag).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from radiance.errors import InputError
from radiance.files import write_text
from radiance.schedule import EPOCHS_RULE
from radiance.settings import (MODELS, direction, folder, internal, positive_float, positive_int, radius, setting,
                               vector3, weight, whole_number)


# 224 cells (photos above ~220 px): the 500-px arc 24.33 dB held out against 24.09 at 160; 160^3 with 12
# features peaked at 1.2-1.6 GiB on the 200-pixel scenes, which stay below the cap (147 cells on the table)
AUTO_GRID_RES_MAX = 224
AUTO_START_FRACTION = 0.4  # 64 of 160, the fixed start that the table benchmarks were measured with
AUTO_DISTORTION = 0.01  # with a background grid: beer 24.19 -> 24.90 dB at 6 epochs (README, photos)
AUTO_ENTROPY = 0.01  # with a background grid, from half an epoch on: clears the box's haze (README)
# A config.json written before these settings existed: what its run had instead of the default
BEFORE_SETTING = {"fit": {"entropy_weight": 0.0, "entropy_epochs": 1e6}, "field": {"outer_detail": 0}}


@dataclass
class FieldConfig:
    """Voxel grid + MLP decoder (DVGO-style). Flags' help describes grid_res, outer_res and ndc.

    grid_res: 0 (the default) is resolved when the fit starts and saved: one voxel per pixel footprint at
        the object, at most AUTO_GRID_RES_MAX.
    grid_res_start: voxels along the longest axis at the start (0: AUTO_START_FRACTION x grid_res); the
        grid grows in steps up to grid_res (coarse to fine).
    features: channels of the feature grid (at least 3: the first three are the colour logits);
        hidden/layers: width and count of the decoder's hidden layers.
    view_freqs: positional-encoding frequencies of the viewing direction fed to the decoder.
    alpha_init: opacity of one first-resolution march step in an untrained grid (sets the softplus shift;
        small = empty). Keep it above FitConfig.weight_threshold, or no sample is coloured.
    outer_res: -1 (the default) is auto (train.grid_model.outer_resolution): 64 or 96 for photos, 0 for
        datasets with a known background colour such as synth renders; outer_samples: the background
        grid's samples per ray.
    outer_detail: -1 (the default) is auto (train.grid_model.detail_resolution), resolved and saved.
    box: the region the fit chose to model, box_min then box_max (6 world-space floats), recorded when
        the box shrinks to the object after the coarse stage (None: the scene box). A record: the
        checkpoints' geometry is what places the grid when a run is resumed or rendered.
    """

    grid_res: int = setting(0, "final voxels along the box's longest axis", parse=positive_int, model="grid",
                            default_text="one voxel per pixel footprint at the object, at most "
                                         f"{AUTO_GRID_RES_MAX}")
    grid_res_start: int = internal(0)
    features: int = internal(12)
    hidden: int = internal(32)
    layers: int = internal(2)
    view_freqs: int = internal(4)
    alpha_init: float = internal(4e-3)
    outer_res: int = setting(-1, "cells per axis of the background grid for what lies outside the box (floor, "
                                 "walls, room); 0 = none", parse=whole_number, model="grid",
                             default_text="64 for photos, 96 above 200 px on their long side; 0 for renders "
                                          "with a known background")
    outer_detail: int = setting(-1, "cells per axis of the background's colour detail grid (the texture of the "
                                    "floor and walls in large photos); 0 = none", parse=whole_number, model="grid",
                                default_text="from the photos' long side: 128 up to 125 px, 192 to 175, 256 "
                                             "above, at least 2x the background grid's")
    outer_samples: int = internal(64)
    box: tuple[float, ...] | None = internal(None)
    ndc: str = setting("auto", "model the scene in normalized device coordinates, samples linear in disparity "
                               "out to infinity (forward-facing captures, as LLFF); auto: on when every camera "
                               "looks one way and the dataset has near/far bounds", choices=("auto", "on", "off"),
                       model="grid")


@dataclass
class FitConfig:
    """Optimisation schedule. Epoch = one shuffled pass over every training ray. Flags' help describes
    epochs, batch_rays, the loss weights, background, seed, budget_minutes, eval_every and exposure.

    lr_grid: Adam's rate for the grids. 0.4: one epoch of 4096-ray steps on a 200-px object reached 32.5 dB
        (0.1: 30.3, 0.8: 32.2); a sharper density culls more empty space, so its steps are faster too.
    lr_background: the same for the background's grids (outer, detail): at 0.4 beer ended 0.5 dB lower.
    upsample_epochs: epochs (fractions allowed) after which the grid doubles, until grid_res.
    step_ratio: ray-march step in voxels of the current grid.
    weight_threshold: samples whose compositing weight is below this are not coloured (no feature lookup).
    occupancy_threshold: a cell is empty when its (dilated) per-step opacity is below this.
    occupancy_every: steps between occupancy-grid refreshes; occupancy_start: epochs before the first.
    distortion_weight, entropy_weight: -1 (the default) is auto: AUTO_DISTORTION / AUTO_ENTROPY when a
        background grid is fitted (photos), 0 otherwise (resolved and saved). The entropy term is switched
        on after entropy_start of the run or entropy_epochs epochs, whichever comes first (from the start
        it keeps the surfaces from forming: every ray's opacity starts small). Beer's 9 epochs from epoch
        0.5 instead of 2.25: -0.7 dB at epoch 1, +0.3, +0.7, +0.2 at epochs 2-4, the same 31.14 dB at the
        end, epoch 3 reached in 219 s instead of 266 (the box's haze, coloured at every sample, clears
        sooner).
    epochs: 0 = sized to the dataset (radiance.schedule.default_epochs; resolved and saved).
    budget_minutes: 0 = no limit; eval_every: 0 = at epoch ends only.
    """

    epochs: int = setting(0, "epochs to train (on --resume: the new total)", parse=positive_int, on_resume=True,
                          default_text=f"sized to the dataset: {EPOCHS_RULE}")
    batch_rays: int = setting(4096, "rays per step", parse=positive_int)
    lr_grid: float = internal(0.4)
    lr_background: float = internal(0.1)
    lr_mlp: float = internal(1e-3)
    lr_decay: float = internal(0.1)
    tv_weight: float = setting(0.0, "total-variation weight on the density grid (sparse captures)", name="--tv",
                               parse=weight, model="grid", metavar="X")
    distortion_weight: float = setting(-1.0, "distortion-loss weight (mip-NeRF 360; concentrates each ray's "
                                             "weights)", name="--distortion", parse=weight, model="grid",
                                       metavar="X", default_text=f"{AUTO_DISTORTION} with a background grid, else 0")
    entropy_weight: float = setting(-1.0, "weight of the entropy of each ray's box-only opacity (clears the box's "
                                          "haze in front of the background grid)", name="--entropy", parse=weight,
                                    model="grid", metavar="X",
                                    default_text=f"{AUTO_ENTROPY} with a background grid, else 0")
    entropy_start: float = internal(0.25)
    entropy_epochs: float = internal(0.5)
    upsample_epochs: tuple[float, ...] = internal((0.25, 0.5))
    step_ratio: float = internal(0.5)
    weight_threshold: float = internal(1e-3)
    occupancy_threshold: float = internal(1e-3)
    occupancy_every: int = internal(16)
    occupancy_start: float = internal(0.1)
    background: str = setting("auto", "what the rays see past the field: auto (the dataset's own colour, as "
                                      "synth renders have; else learned), white, black, or one learned colour",
                              choices=("auto", "white", "black", "learned"))
    seed: int = setting(0, "seed of the ray shuffling", parse=whole_number)
    budget_minutes: float = setting(0.0, "stop after this much training time (evaluates and checkpoints the "
                                         "partial epoch)", name="--budget", parse=positive_float, on_resume=True,
                                    metavar="MINUTES", default_text="no limit")
    eval_every: int = setting(0, "also evaluate the held-out views every STEPS steps (finer quality-against-time "
                                 "curves)", parse=positive_int, metavar="STEPS", default_text="at epoch ends only")
    exposure: bool = setting(False, "learn a colour scale and offset per photo (phones change exposure); "
                                    "held-out views are rendered and scored without one")


@dataclass
class NerfConfig:
    """The MLP NeRF baseline (``model = "nerf"``); defaults are the paper's (Mildenhall et al. 2020).

    skip follows the reference code's skips=[4]; lr decays by FitConfig.lr_decay over the run.
    """

    pos_freqs: int = setting(10, "position encoding frequencies", parse=positive_int, model="nerf")
    dir_freqs: int = setting(4, "direction encoding frequencies", parse=positive_int, model="nerf")
    layers: int = setting(8, "trunk layers", name="--nerf-layers", parse=positive_int, model="nerf")
    width: int = setting(256, "trunk width", name="--nerf-width", parse=positive_int, model="nerf")
    skip: int = setting(4, "trunk layer (0-based) after which the encoded position is concatenated again",
                        name="--nerf-skip", parse=whole_number, model="nerf")
    dir_width: int = setting(128, "direction branch width", parse=positive_int, model="nerf")
    coarse_samples: int = setting(64, "stratified samples per ray", parse=positive_int, model="nerf")
    fine_samples: int = setting(128, "importance samples per ray, added for the fine network", parse=positive_int,
                                model="nerf")
    lr: float = setting(5e-4, "Adam learning rate", name="--nerf-lr", parse=positive_float, model="nerf",
                        metavar="X")


@dataclass
class RenderConfig:
    """Evaluation and orbit rendering: rays per render chunk, the orbit GIF's frames and width (0: the
    photos'). ``radiance render`` takes its own flags (--frames, --no-orbit)."""

    chunk_rays: int = internal(32768)
    orbit: bool = internal(True)
    orbit_frames: int = internal(120)
    orbit_res: int = internal(0)


@dataclass
class FrameConfig:
    """Overrides of the scene frame found from the cameras (radiance.frame); None keeps the found value."""

    center: tuple[float, float, float] | None = setting(
        None, "object centre, world coordinates (write --center=-1,2,3 when X is negative)", parse=vector3,
        metavar="X,Y,Z", default_text="where the optical axes meet")
    radius: float | None = setting(None, "object region radius (world units): the box is centre +- R",
                                   parse=radius, metavar="R", default_text="from the cameras")
    up: tuple[float, float, float] | None = setting(None, "world up direction",
                                                    parse=direction, metavar="X,Y,Z",
                                                    default_text="the cameras' mean up")


@dataclass
class RunConfig:
    """A whole run: data, device, field, fit and render settings. data: the dataset folder (absolute)."""

    data: str = internal("")
    device: str = setting("cpu", "device to fit and render on", choices=("cpu", "cuda"), on_resume=True)
    model: str = setting("grid", "voxel grid or the MLP NeRF baseline", choices=MODELS, default_text="grid")
    downscale: int = setting(1, "train on images reduced N times by area averaging", parse=positive_int)
    holdout_every: int | None = setting(None, "hold out every Nth image", parse=positive_int,
                                        default_text="the format's own split")
    masks: str | None = setting(None, "per-photo object masks (white = object, <name>.png): fit the object alone "
                                      "over a white background", parse=folder, metavar="DIR", default_text="none")
    field: FieldConfig = dataclasses.field(default_factory=FieldConfig)
    fit: FitConfig = dataclasses.field(default_factory=FitConfig)
    render: RenderConfig = dataclasses.field(default_factory=RenderConfig)
    nerf: NerfConfig = dataclasses.field(default_factory=NerfConfig)
    frame: FrameConfig = dataclasses.field(default_factory=FrameConfig)

    @staticmethod
    def default(model: str = "grid") -> RunConfig:
        """The full-size settings; for ``model="nerf"`` the paper's 1024-ray batches and smaller render
        chunks (a chunk's 192 samples per ray hold ~90 encoded inputs each)."""
        if model == "nerf":
            return RunConfig(model="nerf", fit=FitConfig(batch_rays=1024), render=RenderConfig(chunk_rays=4096))
        return RunConfig()

    @staticmethod
    def tiny(model: str = "grid") -> RunConfig:
        """Seconds-long fits of 32x32 scenes, for tests (for NeRF: a 3 x 64 trunk, 32 + 32 samples)."""
        if model == "nerf":
            return RunConfig(model="nerf", fit=FitConfig(epochs=6, batch_rays=512),
                             render=RenderConfig(chunk_rays=2048, orbit_frames=8),
                             nerf=NerfConfig(pos_freqs=6, dir_freqs=2, layers=3, width=64, skip=1, dir_width=32,
                                             coarse_samples=32, fine_samples=32, lr=5e-3))
        return RunConfig(field=FieldConfig(grid_res=32, grid_res_start=16, features=6, hidden=32, alpha_init=2e-2),
                         fit=FitConfig(epochs=6, batch_rays=512, lr_grid=0.1, upsample_epochs=(2.0,),
                                       occupancy_start=2.0, occupancy_every=4, weight_threshold=1e-4),
                         render=RenderConfig(chunk_rays=8192, orbit_frames=8))

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=2)

    @staticmethod
    def from_json(text: str) -> RunConfig:
        """The config of ``to_json``; also a config.json of an older version: keys it lacks take their
        defaults, except ``fit.entropy_weight`` and ``field.outer_detail`` (0: saved before the term and
        the grid existed, the run had neither)."""
        raw = json.loads(text)
        parts = {f.name: f.default_factory for f in dataclasses.fields(RunConfig) if dataclasses.is_dataclass(
            f.default_factory)}
        kwargs = {k: v for k, v in raw.items() if k not in parts}
        for key, cls in parts.items():
            values = dict(raw.get(key, {}))
            if key in raw:
                values = {**BEFORE_SETTING.get(key, {}), **values}
            kwargs[key] = cls(**_tuples(cls, values))
        return RunConfig(**kwargs)

    @staticmethod
    def load(path: Path) -> RunConfig:
        """A run's config.json; InputError naming the file when it is missing or not a valid config."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path} is missing: {path.parent} is not a run folder written by `radiance fit`")
        try:
            return RunConfig.from_json(path.read_text())
        except (ValueError, TypeError) as exc:
            raise InputError(f"{path} is not a valid run config ({exc}); start a new run instead") from None

    def save(self, path: Path) -> None:
        """Write as JSON atomically (temporary file, then rename)."""
        write_text(path, self.to_json())


def _tuples(cls, values: dict) -> dict:
    """``values`` with the JSON lists of ``cls``'s tuple-typed fields turned back into tuples."""
    tuple_fields = {f.name for f in dataclasses.fields(cls) if "tuple" in str(f.type)}
    return {k: tuple(v) if k in tuple_fields and isinstance(v, list) else v for k, v in values.items()}
