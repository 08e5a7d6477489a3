"""fit(dataset, cfg, run_dir) -> FitResult: epochs of shuffled training rays, held-out metrics, checkpoints.

Run folder: config.json (every setting), metrics.json / metrics.csv (one record per epoch),
ckpt/epoch_NNN.npz (plain arrays: field, optimizer moments, step; written to a temporary name and
renamed, so a kill never leaves a half-written one). ``resume=True`` continues from the newest.
Each step is one evaluation: render, loss, backward, Adam. Values that change per step (batch offset,
jitter seed, learning rates) are opaque so the steady state compiles no new kernels.
The model is cfg.model: "grid" (VoxelField) or "nerf" (MlpField, radiance.nerf); both implement ``Field``.
Grid-only steps (resolution schedule, occupancy, TV) run for the grid alone; NeRF adds its coarse loss.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Protocol

import drjit as dr
import mitsuba as mi
import numpy as np
from drjit.opt import Adam
from tqdm import tqdm

from radiance import frame
from radiance.config import AUTO_DISTORTION, AUTO_ENTROPY, AUTO_GRID_RES_MAX, AUTO_START_FRACTION, RunConfig
from radiance.data.dataset import Dataset
from radiance.errors import InputError
from radiance.render.views import psnr, ssim
from radiance.field.grid import MLP_KEY, VoxelField
from radiance.field.nerf import COARSE_KEY, FINE_KEY, MlpField
from radiance.field.volume import RayOutput, camera_rays, render_image, sigmoid, to_rays

GRID_KEYS = ("density", "features", "outer_density", "outer_features")
EXTRA_KEYS = ("background", "exposure")  # optimised beside the field, saved as plain arrays
MODELS = ("grid", "nerf")


class Field(Protocol):
    """What the trainer and renderer need of a model (VoxelField, MlpField).

    Parameters live in the optimizer (a dict-like of Dr.Jit arrays); ``load`` hands them over before
    a render; ``state`` / ``params_from_state`` convert them to and from plain numpy arrays.
    """

    @property
    def center(self) -> np.ndarray: ...  # (3,) world-space centre of the modelled box

    def initial_params(self) -> dict: ...

    def load(self, params) -> None: ...

    def render(self, origins: mi.Array3f, dirs: mi.Array3f, jitter: mi.Float,
               background: mi.Array3f) -> RayOutput: ...

    def state(self, params) -> dict[str, np.ndarray]: ...

    def params_from_state(self, state: dict) -> dict: ...


@dataclass(frozen=True)
class Metrics:
    """Held-out quality after one epoch. psnr in dB; elapsed_s: training time so far (no evaluation);
    samples_per_s: density samples per second; color_samples_per_ray: mean samples decoded by the MLP."""

    epoch: int
    psnr: float
    ssim: float
    loss: float
    elapsed_s: float
    rays_per_s: float
    samples_per_s: float
    grid_res: int
    color_samples_per_ray: float = 0.0
    epoch_fraction: float = 1.0  # < 1: taken inside the epoch (eval_every) or at a budget stop


@dataclass(frozen=True)
class FitResult:
    """A finished (or extended) fit: its folder and per-epoch metrics."""

    run_dir: Path
    metrics: tuple[Metrics, ...]


@dataclass
class TrainRays:
    """Every training pixel as a ray: origins, unit directions (Array3f, world), target colours and the
    index of its photo within the training split (UInt32)."""

    origins: mi.Array3f
    dirs: mi.Array3f
    rgb: mi.Array3f
    count: int
    image: mi.UInt32


def training_rays(dataset: Dataset) -> TrainRays:
    """All rays of the training split, in image-then-row-major order."""
    os_, ds_ = zip(*(camera_rays(dataset.cameras[i]) for i in dataset.train))
    o, d = to_rays(np.concatenate(os_), np.concatenate(ds_))
    rgb = dataset.images[dataset.train].reshape(-1, 3)
    image = np.repeat(np.arange(len(dataset.train), dtype=np.uint32), len(rgb) // len(dataset.train))
    return TrainRays(o, d, mi.Array3f(np.ascontiguousarray(rgb.T, dtype=np.float32)), len(rgb), mi.UInt32(image))


def scene_box(dataset: Dataset) -> tuple[np.ndarray, np.ndarray]:
    """World box to model: the dataset's bbox, else a cube around where the cameras look.

    Without a bbox the centre is the least-squares point nearest every optical axis and the half-size
    half the median camera distance to it (a capture all around an object).
    """
    if dataset.bbox is not None:
        return np.asarray(dataset.bbox[0], float), np.asarray(dataset.bbox[1], float)
    centers = np.stack([c.center for c in dataset.cameras])
    axes = np.stack([c.world_from_cam[:3, 2] for c in dataset.cameras])
    proj = np.eye(3)[None] - axes[:, :, None] * axes[:, None, :]
    if np.linalg.cond(proj.sum(0)) < 1e4:  # optical axes meet: an inward-facing capture
        center = np.linalg.solve(proj.sum(0), np.einsum("nij,nj->i", proj, centers))
        half = 0.5 * float(np.median(np.linalg.norm(centers - center, axis=1)))
        return center - half, center + half
    if dataset.bounds is None:
        raise InputError(f"{dataset.root}: the cameras all look one way and the dataset has no near/far bounds, "
                         "so no box can be placed; use a dataset with poses_bounds.npy or a COLMAP model")
    near, far = np.median(dataset.bounds, axis=0)  # forward-facing: the box spans the depth range ahead
    center = centers.mean(axis=0) + axes.mean(axis=0) * 0.5 * (near + far)
    half = 0.5 * (far - near)
    return center - half, center + half


def resolve_background(cfg: RunConfig, dataset: Dataset) -> str | tuple[float, float, float]:
    """'learned' or a fixed sRGB colour, from cfg.fit.background ('auto' takes the dataset's own)."""
    named = {"white": (1.0, 1.0, 1.0), "black": (0.0, 0.0, 0.0)}
    choice = cfg.fit.background
    if choice == "auto":
        own = dataset.background
        return tuple(float(c) for c in own) if own is not None else "learned"
    if choice == "learned":
        return "learned"
    if choice not in named:
        raise InputError(f"unknown background {choice!r}; use auto, white, black or learned")
    return named[choice]


def background_color(opt: Adam, fixed) -> mi.Array3f:
    """Array3f (width 1) background: fixed colour, or sigmoid of the learned logits in ``opt``."""
    if fixed != "learned":
        return mi.Array3f(*fixed)
    logits = opt["background"]
    return sigmoid(mi.Array3f(*(dr.gather(mi.Float, logits, i) for i in range(3))))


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


def make_optimizer(cfg: RunConfig, params: dict, background, n_photos: int = 0) -> Adam:
    """Adam over the field's parameters, plus the learned background colour and, with cfg.fit.exposure,
    a log-scale and offset (3 + 3 floats) per training photo (n_photos)."""
    opt = Adam(lr=cfg.fit.lr_mlp)
    for key, value in params.items():
        opt[key] = value
    if background == "learned":
        opt["background"] = dr.zeros(mi.Float, 3)
    if cfg.fit.exposure and n_photos:
        opt["exposure"] = dr.zeros(mi.Float, 6 * n_photos)
    set_learning_rates(opt, cfg, 0.0)
    return opt


def set_learning_rates(opt: Adam, cfg: RunConfig, progress: float) -> None:
    """Exponential decay to lr_decay x the initial rates at progress 1 (fraction of all steps)."""
    scale = cfg.fit.lr_decay ** min(progress, 1.0)
    if cfg.model == "nerf":
        base = cfg.nerf.lr
        rates = {COARSE_KEY: base * scale, FINE_KEY: base * scale}
    else:
        base = cfg.fit.lr_mlp
        rates = {key: cfg.fit.lr_grid * scale for key in GRID_KEYS if key in opt}
        rates[MLP_KEY] = base * scale
    for key in EXTRA_KEYS:
        if key in opt:
            rates[key] = base * 10 * scale
    opt.set_learning_rate(rates)


def outer_resolution(cfg: RunConfig, dataset: Dataset) -> int:
    """Cells per axis of the background grid: cfg.field.outer_res, or for -1 (auto) 64 when the dataset has
    no known background colour (photos of a real place) and 0 when it has one (synth renders)."""
    if cfg.field.outer_res >= 0:
        return cfg.field.outer_res
    return 0 if dataset.background is not None else 64


def uses_ndc(cfg: RunConfig, dataset: Dataset) -> bool:
    """Whether the voxel grid lives in normalized device coordinates: cfg.field.ndc "on" or "off", or for
    "auto" when the capture is forward-facing (dataset.frame) and has near/far bounds. InputError for "on"
    without bounds or an unknown value."""
    choice = cfg.field.ndc
    if choice not in ("auto", "on", "off"):
        raise InputError(f"unknown ndc setting {choice!r}; use auto, on or off")
    if choice == "on" and dataset.bounds is None:
        raise InputError(f"{dataset.root}: --ndc on needs near/far bounds (poses_bounds.npy, a COLMAP model or "
                         "a synth dataset); use --ndc off")
    if choice == "auto":
        return dataset.frame is not None and dataset.frame.forward_facing and dataset.bounds is not None
    return choice == "on"


def grid_box(cfg: RunConfig, dataset: Dataset):
    """(box_min (3,), box_max (3,), NdcSpace or None) of the voxel grid: the scene box (world), or for an NDC
    grid (uses_ndc) the NDC box of the photos' views."""
    if not uses_ndc(cfg, dataset):
        return (*scene_box(dataset), None)
    space = frame.ndc_space(dataset.cameras, dataset.bounds)
    box = frame.ndc_box(space, dataset.cameras)
    return box[0], box[1], space


def auto_grid_res(dataset: Dataset, box_min, box_max, space) -> int:
    """Voxels along the grid box's longest side so that one voxel spans one pixel footprint at the object
    (the median camera distance to the box centre over fx; for an NDC box, 2 / width: a pixel's NDC size),
    at most AUTO_GRID_RES_MAX and at least 16. Finer voxels than pixels only add unconstrained cells."""
    extent = float(np.max(np.asarray(box_max) - np.asarray(box_min)))
    if space is not None:
        footprint = 2.0 / float(np.median([c.width for c in dataset.cameras]))
    else:
        centre = 0.5 * (np.asarray(box_min) + np.asarray(box_max))
        footprint = float(np.median([np.linalg.norm(c.center - centre) / c.fx for c in dataset.cameras]))
    return int(np.clip(round(extent / footprint), 16, AUTO_GRID_RES_MAX))


def resolve_config(cfg: RunConfig, dataset: Dataset) -> RunConfig:
    """cfg with its automatic settings replaced by numbers for this dataset, so the saved config repeats the
    run: grid resolutions 0 (auto_grid_res; the start AUTO_START_FRACTION of the end), distortion and entropy
    weights -1 (AUTO_DISTORTION and AUTO_ENTROPY with a background grid, else 0)."""
    f, fc = cfg.field, cfg.fit
    if cfg.model != "grid" or (f.grid_res and f.grid_res_start and fc.distortion_weight >= 0
                               and fc.entropy_weight >= 0):
        return cfg
    if fc.distortion_weight < 0 or fc.entropy_weight < 0:
        background = not uses_ndc(cfg, dataset) and outer_resolution(cfg, dataset) > 0
        if fc.distortion_weight < 0:
            fc = replace(fc, distortion_weight=AUTO_DISTORTION if background else 0.0)
        if fc.entropy_weight < 0:
            fc = replace(fc, entropy_weight=AUTO_ENTROPY if background else 0.0)
    res = f.grid_res or auto_grid_res(dataset, *grid_box(cfg, dataset))
    start = f.grid_res_start or max(8, round(AUTO_START_FRACTION * res))
    return replace(cfg, field=replace(f, grid_res=res, grid_res_start=start), fit=fc)


def make_field(cfg: RunConfig, dataset: Dataset) -> Field:
    """The model cfg.model names, over the dataset's scene box (see scene_box), or for a grid in normalized
    device coordinates (uses_ndc) over the NDC box of the photos' views, with no background grid."""
    if cfg.model not in MODELS:
        raise InputError(f"unknown model {cfg.model!r}; use one of {', '.join(MODELS)}")
    if cfg.model == "nerf":
        try:
            return MlpField(cfg.nerf, *scene_box(dataset), seed=cfg.fit.seed)
        except ValueError as exc:
            raise InputError(f"bad NeRF settings: {exc}") from None
    cfg = resolve_config(cfg, dataset)
    box_min, box_max, space = grid_box(cfg, dataset)
    near = 0.5 * float(np.min(dataset.bounds[:, 0])) if dataset.bounds is not None else 0.0
    outer_res = outer_resolution(cfg, dataset)
    if space is not None:
        if cfg.field.outer_res > 0:
            raise InputError("--outer-res needs a world-box fit: an NDC grid already reaches infinity (or --ndc off)")
        outer_res = 0
    return VoxelField(replace(cfg.field, outer_res=outer_res), box_min, box_max, seed=cfg.fit.seed,
                      step_ratio=cfg.fit.step_ratio, weight_threshold=cfg.fit.weight_threshold,
                      distortion_weight=cfg.fit.distortion_weight, outer_near=near, ndc=space)


# ---------------------------------------------------------------- checkpoints

def checkpoint_path(run_dir: Path, epoch: int) -> Path:
    return Path(run_dir) / "ckpt" / f"epoch_{epoch:03d}.npz"


def save_checkpoint(path: Path, field: Field, opt: Adam, epoch: int, step: int, elapsed_s: float) -> None:
    """Write field + optimizer state as plain arrays, atomically (temp file, then rename)."""
    arrays = {f"field.{k}": v for k, v in field.state(opt).items()}
    for key, (value, _, _, (t, m, v, _)) in opt.state.items():
        arrays[f"opt.{key}.m"] = np.asarray(m)
        arrays[f"opt.{key}.v"] = np.asarray(v)
        arrays[f"opt.{key}.t"] = np.asarray(t)
        if key in EXTRA_KEYS:
            arrays[key] = np.asarray(value)
    arrays.update(epoch=np.array(epoch), step=np.array(step), elapsed_s=np.array(elapsed_s))
    odd = sorted(k for k, a in arrays.items() if a.dtype.kind not in "biuf")
    if odd:  # refused before the file is opened (np.savez's allow_pickle=False would leave a partial temp file)
        raise TypeError(f"checkpoint entries {', '.join(odd)} are not numeric arrays; checkpoints hold plain arrays only")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, allow_pickle=False, **arrays)
    os.replace(tmp, path)


def load_checkpoint(path: Path) -> dict[str, np.ndarray]:
    """Arrays of a checkpoint; InputError naming the file when it is missing or corrupt."""
    if not path.is_file():
        raise InputError(f"checkpoint {path} is missing; run `radiance fit` first (or pick another --epoch)")
    try:
        with np.load(path, allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except Exception as exc:  # zipfile/ValueError/OSError: any unreadable file is the same problem
        raise InputError(f"checkpoint {path} is corrupt ({type(exc).__name__}); delete it and resume "
                         "from an earlier epoch") from None


def restore(field: Field, state: dict, cfg: RunConfig, background, path: Path | str = "checkpoint") -> Adam:
    """Field parameters and an optimizer with its moments, from checkpoint arrays (read from ``path``)."""
    try:
        params = field.params_from_state({k[6:]: v for k, v in state.items() if k.startswith("field.")})
        missing = [key for key in ("step", "elapsed_s") if key not in state]
        if missing:
            raise KeyError(", ".join(missing))
        for key, value in params.items():
            size = np.asarray(value).size
            for moment in ("m", "v"):
                if f"opt.{key}.{moment}" in state and state[f"opt.{key}.{moment}"].size != size:
                    raise ValueError(f"optimizer state opt.{key}.{moment} has the wrong size")
    except (KeyError, ValueError) as exc:
        raise InputError(f"{path} does not match this run's config ({exc}); delete it to resume from an earlier "
                         "epoch") from None
    opt = make_optimizer(cfg, params, background)
    for key in EXTRA_KEYS:
        if key in state:
            opt[key] = mi.Float(state[key])
    for key in list(opt.state):
        if f"opt.{key}.m" in state:
            value, promoted, lr, (t, m, v, vmax) = opt.state[key]
            tp = type(m)
            opt.state[key] = (value, promoted, lr, (type(t)(state[f"opt.{key}.t"]), tp(state[f"opt.{key}.m"]),
                                                    tp(state[f"opt.{key}.v"]), vmax))
    return opt


def latest_epoch(run_dir: Path) -> int:
    """Newest epoch with a checkpoint (ckpt/epoch_NNN.npz) in run_dir, 0 when none."""
    found = [int(m.group(1)) for p in (Path(run_dir) / "ckpt").glob("epoch_*.npz")
             if (m := re.fullmatch(r"epoch_(\d+)\.npz", p.name))]
    return max(found, default=0)


def load_run(run_dir: Path) -> tuple[RunConfig, Dataset]:
    """A run's config and its dataset (as the fit saw it); InputError when either is missing or bad."""
    from radiance.data.dataset import load_dataset

    cfg = RunConfig.load(Path(run_dir) / "config.json")
    return cfg, load_dataset(cfg.data, downscale=cfg.downscale, holdout_every=cfg.holdout_every,
                             center=cfg.frame.center, radius=cfg.frame.radius, up=cfg.frame.up, masks=cfg.masks)


def restore_run(run_dir: Path, cfg: RunConfig, dataset: Dataset, epoch: int):
    """(field, optimizer, background Array3f) of a run's checkpoint at ``epoch``."""
    if epoch <= 0:
        raise InputError(f"{run_dir}: no checkpoint in {Path(run_dir) / 'ckpt'}; run `radiance fit` first")
    field = make_field(cfg, dataset)
    background = resolve_background(cfg, dataset)
    opt = restore(field, load_checkpoint(checkpoint_path(run_dir, epoch)), cfg, background)
    field.load(opt)
    return field, opt, background_color(opt, background)


# ---------------------------------------------------------------- evaluation and records

def evaluate_views(field: Field, dataset: Dataset, background, chunk: int) -> tuple[float, float]:
    """Mean PSNR (dB) and SSIM over the held-out views."""
    scores = []
    for i in dataset.test:
        rgb, _, _ = render_image(field, dataset.cameras[i], background, chunk)
        scores.append((psnr(rgb, dataset.images[i]), ssim(rgb, dataset.images[i])))
    return tuple(float(np.mean(s)) for s in zip(*scores)) if scores else (float("nan"), float("nan"))


def write_metrics(run_dir: Path, records: list[Metrics]) -> None:
    rows = [asdict(r) for r in records]
    tmp = run_dir / ".metrics.json.tmp"
    tmp.write_text(json.dumps(rows, indent=2))
    os.replace(tmp, run_dir / "metrics.json")
    with open(run_dir / ".metrics.csv.tmp", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["epoch"])
        writer.writeheader()
        writer.writerows(rows)
    os.replace(run_dir / ".metrics.csv.tmp", run_dir / "metrics.csv")


def read_metrics(run_dir: Path) -> list[Metrics]:
    path = Path(run_dir) / "metrics.json"
    return [Metrics(**r) for r in json.loads(path.read_text())] if path.is_file() else []


# ---------------------------------------------------------------- the loop

def exposed(rgb: mi.Array3f, exposure: mi.Float, photo: mi.UInt32) -> mi.Array3f:
    """rgb as photo ``photo`` recorded it: rgb * exp(s) + b with that photo's (s, b) from ``exposure``
    (6 floats per photo), centred on the mean over photos so an average photo, and a held-out view
    rendered without correction, see the field's own colour."""
    idx = dr.arange(mi.UInt32, dr.width(exposure) // 6)

    def centred(offset):
        per_photo = dr.gather(mi.Array3f, exposure, 2 * idx + offset)
        mean = mi.Array3f(*(dr.mean(c) for c in per_photo))
        return dr.gather(mi.Array3f, exposure, 2 * photo + offset) - mean

    return rgb * dr.exp(centred(0)) + centred(1)


def train_step(field, opt, rays: TrainRays, perm, start: int, n: int, step: int, background, cfg):
    """One step on rays perm[start:start + n]; returns (colour MSE Float, RayOutput)."""
    ids = dr.gather(mi.UInt32, perm, dr.opaque(mi.UInt32, start) + dr.arange(mi.UInt32, n))
    jitter = mi.sample_tea_float32(ids, dr.opaque(mi.UInt32, step))
    field.load(opt)
    out = field.render(dr.gather(mi.Array3f, rays.origins, ids), dr.gather(mi.Array3f, rays.dirs, ids), jitter,
                       background_color(opt, background))
    target = dr.gather(mi.Array3f, rays.rgb, ids)
    rgb = out.rgb if "exposure" not in opt else exposed(out.rgb, opt["exposure"], dr.gather(mi.UInt32, rays.image, ids))
    mse = dr.mean(dr.squared_norm(rgb - target)) / 3.0
    loss = mse
    if cfg.model == "nerf":  # the paper's loss: coarse and fine colour errors, summed
        coarse = out.coarse_rgb if "exposure" not in opt else exposed(out.coarse_rgb, opt["exposure"],
                                                                       dr.gather(mi.UInt32, rays.image, ids))
        loss = loss + dr.mean(dr.squared_norm(coarse - target)) / 3.0
    if cfg.fit.distortion_weight > 0 and out.distortion is not None:
        loss = loss + cfg.fit.distortion_weight * out.distortion
    if out.entropy is not None:
        loss = loss + cfg.fit.entropy_weight * out.entropy
    if cfg.fit.tv_weight > 0 and cfg.model == "grid":
        loss = loss + cfg.fit.tv_weight * field.tv_loss(opt)
    mse = dr.detach(mse)
    dr.schedule(mse)  # evaluated with the optimizer's update: reading it back launches no extra kernel
    dr.backward(loss, flags=dr.ADFlag.Default | dr.ADFlag.AllowNoGrad)  # a batch may miss the box
    opt.step()
    return mse, out


@dataclass
class EpochTally:
    """Running sums of the epoch in progress (rays, samples, loss) and its training seconds so far."""

    rays: int = 0
    samples: int = 0
    colors: int = 0
    loss: float = 0.0
    seconds: float = 0.0

    def add(self, n: int, loss: float, out: RayOutput) -> None:
        self.rays, self.loss = self.rays + n, self.loss + loss * n
        self.samples, self.colors = self.samples + out.n_density, self.colors + out.n_color


def measure(field: Field, opt: Adam, dataset: Dataset, cfg: RunConfig, background, epoch: int, elapsed: float,
            tally: EpochTally, n_rays: int) -> Metrics:
    """Held-out metrics of the current parameters, with the epoch's training rates (epoch is 1-based)."""
    field.load(opt)
    value_psnr, value_ssim = evaluate_views(field, dataset, background_color(opt, background), cfg.render.chunk_rays)
    seconds = max(tally.seconds, 1e-9)
    return Metrics(epoch, value_psnr, value_ssim, tally.loss / tally.rays, elapsed, tally.rays / seconds,
                   tally.samples / seconds, field.res if cfg.model == "grid" else 0, tally.colors / tally.rays,
                   epoch_fraction=tally.rays / n_rays)


def fit(dataset: Dataset, cfg: RunConfig, run_dir: Path, resume: bool = False, progress: bool = True) -> FitResult:
    """Fit cfg.model to ``dataset`` for cfg.fit.epochs epochs (or cfg.fit.budget_minutes of training),
    writing everything into run_dir. Training time (Metrics.elapsed_s) excludes evaluations."""
    run_dir = Path(run_dir)
    if len(dataset.train) == 0:
        raise InputError(f"{dataset.root}: no training views")
    cfg = resolve_config(cfg, dataset)
    field = make_field(cfg, dataset)
    grid = cfg.model == "grid"
    background = resolve_background(cfg, dataset)
    rays = training_rays(dataset)
    steps_per_epoch = math.ceil(rays.count / cfg.fit.batch_rays)
    total_steps = steps_per_epoch * cfg.fit.epochs
    schedule = resolution_schedule(cfg, steps_per_epoch) if grid else {}
    budget_s = cfg.fit.budget_minutes * 60.0
    epoch, step, elapsed = 0, 0, 0.0
    if not resume and latest_epoch(run_dir):
        raise InputError(f"{run_dir} already holds a fit ({run_dir / 'ckpt'}); continue it with "
                         f"`radiance fit --resume {run_dir}` or choose another --out")
    if resume and latest_epoch(run_dir):
        epoch = latest_epoch(run_dir)
        path = checkpoint_path(run_dir, epoch)
        state = load_checkpoint(path)
        opt = restore(field, state, cfg, background, path)
        step, elapsed = int(state["step"]), float(state["elapsed_s"])
    else:
        opt = make_optimizer(cfg, field.initial_params(), background, len(dataset.train))
    records = [r for r in read_metrics(run_dir) if r.epoch <= epoch] if resume else []
    run_dir.mkdir(parents=True, exist_ok=True)
    cfg.save(run_dir / "config.json")
    bar = tqdm(total=total_steps, initial=step, unit="step", disable=not progress, dynamic_ncols=True)
    last_psnr = records[-1].psnr if records else float("nan")
    stopped = budget_s > 0 and elapsed >= budget_s
    while epoch < cfg.fit.epochs and not stopped:
        perm = mi.UInt32(np.random.default_rng([cfg.fit.seed, epoch]).permutation(rays.count).astype(np.uint32))
        tally = EpochTally()
        for start in range(0, rays.count, cfg.fit.batch_rays):
            t_step = time.perf_counter()
            if step in schedule and schedule[step] != field.res:
                for key, value in field.upsampled(opt, schedule[step]).items():
                    opt[key] = value  # new shape: Adam's moments for it restart
            n = min(cfg.fit.batch_rays, rays.count - start)
            set_learning_rates(opt, cfg, step / total_steps)
            if grid:
                field.entropy_on = cfg.fit.entropy_weight > 0 and step >= cfg.fit.entropy_start * total_steps
            loss, out = train_step(field, opt, rays, perm, start, n, step, background, cfg)
            step += 1
            if grid and step >= cfg.fit.occupancy_start * steps_per_epoch and step % cfg.fit.occupancy_every == 0:
                field.update_occupancy(opt, cfg.fit.occupancy_threshold)
            loss_value = float(loss.numpy()[0])  # already evaluated with the step: a plain copy
            tally.add(n, loss_value, out)
            tally.seconds += time.perf_counter() - t_step
            bar.set_postfix_str(f"epoch {epoch + 1} loss {loss_value:.4f} psnr {last_psnr:.2f} "
                                f"{tally.rays / tally.seconds / 1e3:.2f}k rays/s", refresh=False)
            bar.update(1)
            if budget_s > 0 and elapsed + tally.seconds >= budget_s:
                stopped = True  # a clean stop: the partial epoch is evaluated and checkpointed below
                break
            if cfg.fit.eval_every and step % cfg.fit.eval_every == 0 and start + n < rays.count:
                records.append(measure(field, opt, dataset, cfg, background, epoch + 1, elapsed + tally.seconds,
                                       tally, rays.count))
                last_psnr = records[-1].psnr
                write_metrics(run_dir, records)
        epoch += 1
        elapsed += tally.seconds
        records.append(measure(field, opt, dataset, cfg, background, epoch, elapsed, tally, rays.count))
        last_psnr = records[-1].psnr
        # Metrics first: a kill between the two writes redoes this epoch, never loses its record.
        write_metrics(run_dir, records)
        save_checkpoint(checkpoint_path(run_dir, epoch), field, opt, epoch, step, elapsed)
        r = records[-1]
        where = f"grid {field.res}" if grid else "nerf"
        bar.write(f"epoch {epoch:3d}  psnr {r.psnr:6.2f} dB  ssim {r.ssim:.4f}  loss {r.loss:.5f}"
                  f"  train {elapsed:7.1f} s  {r.rays_per_s / 1e3:.2f}k rays/s  {where}"
                  + (f"  (budget reached at {r.epoch_fraction:.0%} of the epoch)" if stopped else ""))
    bar.close()
    return FitResult(run_dir, tuple(records))
