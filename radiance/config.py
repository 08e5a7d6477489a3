"""RunConfig: every setting of a fit, as plain dataclasses (two levels deep), saved as JSON with each run."""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path

from radiance.errors import InputError


AUTO_GRID_RES_MAX = 160  # 160^3 with 12 features and Adam's moments: 2.9 GiB peak on the 200-pixel table
AUTO_START_FRACTION = 0.4  # 64 of 160, the fixed start that the table benchmarks were measured with
AUTO_DISTORTION = 0.01  # with a background grid: beer 24.19 -> 24.90 dB at 6 epochs (README, photos)
AUTO_ENTROPY = 0.01  # with a background grid, from a quarter of the run: clears the box's haze (README)


@dataclass
class FieldConfig:
    """Voxel grid + MLP decoder (DVGO-style).

    grid_res: voxels along the box's longest axis at the end of training (cubic voxels); 0: one voxel per
        pixel footprint at the object, at most AUTO_GRID_RES_MAX (resolved when the fit starts and saved).
    grid_res_start: the same at the start (0: AUTO_START_FRACTION x grid_res); the grid grows in steps up
        to grid_res (coarse to fine).
    features: channels of the feature grid; hidden/layers: width and count of the decoder's hidden layers.
    view_freqs: positional-encoding frequencies of the viewing direction fed to the decoder.
    alpha_init: opacity of one first-resolution march step in an untrained grid (sets the softplus shift;
        small = empty). Keep it above FitConfig.weight_threshold, or no sample reaches the colour MLP.
    outer_res: cells per axis of the background grid over the contracted space outside the box
        (0: no background model, the box is all there is; -1: 64 for photos, 0 for datasets with a
        known background colour such as synth renders); outer_samples: its samples per ray.
    ndc: "on" models the scene in normalized device coordinates (forward-facing captures: samples linear in
        disparity out to infinity, no background grid), "off" in the world box, "auto" on for a
        forward-facing capture with near/far bounds. The NeRF baseline always uses its world box.
    """

    grid_res: int = 0
    grid_res_start: int = 0
    features: int = 12
    hidden: int = 32
    layers: int = 2
    view_freqs: int = 4
    alpha_init: float = 4e-3
    outer_res: int = -1
    outer_samples: int = 64
    ndc: str = "auto"


@dataclass
class FitConfig:
    """Optimisation schedule. Epoch = one shuffled pass over every training ray.

    upsample_epochs: epochs (fractions allowed) after which the grid doubles, until grid_res.
    step_ratio: ray-march step in voxels of the current grid.
    weight_threshold: samples whose compositing weight is below this skip the colour MLP.
    occupancy_threshold: a cell is empty when its (dilated) per-step opacity is below this.
    occupancy_every: steps between occupancy-grid refreshes; occupancy_start: epochs before the first.
    distortion_weight: weight of mip-NeRF 360's distortion loss (concentrates each ray's weight); -1: auto,
        AUTO_DISTORTION when a background grid is fitted (photos), 0 otherwise (resolved and saved).
    entropy_weight: weight of the binary entropy of each ray's box-only opacity (with a background grid:
        pushes the box to be either opaque or clear along every ray, so what lies behind the box is left to
        the background grid instead of a faint haze in the box); -1: auto, AUTO_ENTROPY with a background
        grid, 0 otherwise (resolved and saved). entropy_start: fraction of the run before it is switched
        on (from the start it keeps the surfaces from forming: every ray's opacity starts small).
    budget_minutes: stop training after this many minutes of training time (0: no limit); the stop
        evaluates and checkpoints the partial epoch. exposure: learn a colour scale and offset per training
        photo (phones change exposure between shots); held-out views are rendered without one.
        eval_every: steps between extra held-out evaluations
        inside an epoch (0: at epoch ends only), for finer quality-against-time curves.
    """

    epochs: int = 20
    batch_rays: int = 16384
    lr_grid: float = 0.1
    lr_mlp: float = 1e-3
    lr_decay: float = 0.1
    tv_weight: float = 0.0
    distortion_weight: float = -1.0
    entropy_weight: float = -1.0
    entropy_start: float = 0.25
    upsample_epochs: tuple[float, ...] = (0.25, 0.5)
    step_ratio: float = 0.5
    weight_threshold: float = 1e-3
    occupancy_threshold: float = 1e-3
    occupancy_every: int = 16
    occupancy_start: float = 0.1
    background: str = "auto"
    seed: int = 0
    budget_minutes: float = 0.0
    eval_every: int = 0
    exposure: bool = False


@dataclass
class NerfConfig:
    """The MLP NeRF baseline (``model = "nerf"``); defaults are the paper's (Mildenhall et al. 2020).

    pos_freqs, dir_freqs: positional-encoding frequencies of positions and view directions.
    layers, width: the trunk; skip: trunk layer (0-based) after which the encoded position is concatenated
        again (the reference code's skips=[4]); dir_width: the direction branch.
    coarse_samples: stratified samples per ray; fine_samples: importance samples added for the fine net.
    lr: Adam learning rate (decays by FitConfig.lr_decay over the run).
    """

    pos_freqs: int = 10
    dir_freqs: int = 4
    layers: int = 8
    width: int = 256
    skip: int = 4
    dir_width: int = 128
    coarse_samples: int = 64
    fine_samples: int = 128
    lr: float = 5e-4


@dataclass
class RenderConfig:
    """Evaluation and orbit rendering."""

    chunk_rays: int = 32768
    orbit: bool = True
    orbit_frames: int = 120
    orbit_res: int = 0


@dataclass
class FrameConfig:
    """Overrides of the scene frame found from the cameras (radiance.frame); None keeps the found value.

    center: (x, y, z) world point; radius: world units (the box is centre +- radius); up: world vector.
    """

    center: tuple[float, float, float] | None = None
    radius: float | None = None
    up: tuple[float, float, float] | None = None


@dataclass
class RunConfig:
    """A whole run: data, device, field, fit and render settings."""

    data: str = ""
    device: str = "cpu"
    model: str = "grid"
    downscale: int = 1
    holdout_every: int | None = None
    masks: str | None = None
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
                         fit=FitConfig(epochs=6, batch_rays=512, upsample_epochs=(2.0,), occupancy_start=2.0,
                                       occupancy_every=4, weight_threshold=1e-4),
                         render=RenderConfig(chunk_rays=8192, orbit_frames=8))

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=2)

    @staticmethod
    def from_json(text: str) -> RunConfig:
        raw = json.loads(text)
        parts = {"field": FieldConfig, "fit": FitConfig, "render": RenderConfig, "nerf": NerfConfig,
                 "frame": FrameConfig}
        kwargs = {k: v for k, v in raw.items() if k not in parts}
        for key, cls in parts.items():
            values = dict(raw.get(key, {}))
            if key == "fit" and "upsample_epochs" in values:
                values["upsample_epochs"] = tuple(values["upsample_epochs"])
            if key == "fit" and key in raw:
                values.setdefault("entropy_weight", 0.0)  # saved before the term existed: the run had none
            if key == "frame":
                values.update({k: tuple(values[k]) for k in ("center", "up") if values.get(k) is not None})
            kwargs[key] = cls(**values)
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
        path = Path(path)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(self.to_json())
        os.replace(tmp, path)
