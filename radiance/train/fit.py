"""fit(dataset, cfg, run_dir) -> FitResult: epochs of shuffled training rays, held-out metrics, checkpoints.

Run folder: config.json (every setting), metrics.json / metrics.csv (one record per epoch, records.py),
ckpt/epoch_NNN.npz (checkpoint.py: parameters, optimizer moments, counters, and the scene and geometry
that render the run without its dataset). ``resume=True`` continues from the newest checkpoint, and
finishes its epoch when that was cut short. The fit holds the run folder's lock throughout, so a second
process cannot write into it; SIGINT and SIGTERM stop it at the next step boundary, with the partial epoch
measured and checkpointed (as a budget stop does), and raise radiance.errors.Interrupted.
Each step is one evaluation: render, loss, backward, Adam. Values that change per step (batch offset,
jitter seed, learning rates) are opaque so the steady state compiles no new kernels.
The model is cfg.model, from radiance.train.registry; what is particular to it (its learning rates, extra
loss terms, schedules) lives in its Model class, reached through the hooks of radiance.train.model.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np
from drjit.opt import Adam
from tqdm import tqdm

from radiance.config import RunConfig
from radiance.data import Dataset
from radiance.errors import InputError, Interrupted
from radiance.field.protocol import Field
from radiance.render.image import render_image
from radiance.schedule import fit_epochs
from radiance.files import folder_lock, write_text
from radiance.metrics import psnr, ssim
from radiance.train.checkpoint import load_checkpoint, restore, save_checkpoint
from radiance.train.checkpoint_files import checkpoint_path, latest_epoch
from radiance.train.model import Model, Steps
from radiance.train.optim import background_color, make_optimizer, set_learning_rates
from radiance.train.rays import TrainRays, batch_size, training_rays
from radiance.train.records import EpochTally, FitResult, Metrics, read_metrics, write_metrics
from radiance.train.registry import build_model, resolve_config
from radiance.train.run import has_scene, model_at
from radiance.train.scene import Scene, resolve_background, scene_of
from radiance.train.signals import StopRequest, stop_requests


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


def train_step(model: Model, opt: Adam, rays: TrainRays, perm, start: int, n: int, step: int, background):
    """One step on rays perm[start:start + n]; returns (colour MSE Float, RayOutput)."""
    ids = dr.gather(mi.UInt32, perm, dr.opaque(mi.UInt32, start) + dr.arange(mi.UInt32, n))
    jitter = mi.sample_tea_float32(ids, dr.opaque(mi.UInt32, step))
    model.field.load(opt)
    out = model.field.render(dr.gather(mi.Array3f, rays.origins, ids), dr.gather(mi.Array3f, rays.dirs, ids),
                             jitter, background_color(opt, background))
    target = dr.gather(mi.Array3f, rays.rgb, ids)

    def colour_error(rgb: mi.Array3f) -> mi.Float:
        if "exposure" in opt:
            rgb = exposed(rgb, opt["exposure"], dr.gather(mi.UInt32, rays.image, ids))
        return dr.mean(dr.squared_norm(rgb - target)) / 3.0

    mse = colour_error(out.rgb)
    loss = model.total_loss(mse, out, opt, colour_error)
    mse = dr.detach(mse)
    dr.schedule(mse)  # evaluated with the optimizer's update: reading it back launches no extra kernel
    dr.backward(loss, flags=dr.ADFlag.Default | dr.ADFlag.AllowNoGrad)  # a batch may miss the box
    opt.step()
    return mse, out


def evaluate_views(field: Field, dataset: Dataset, background, chunk: int) -> tuple[float, float]:
    """Mean PSNR (dB) and SSIM over the held-out views."""
    scores = []
    for i in dataset.test:
        rgb, _, _ = render_image(field, dataset.cameras[i], background, chunk)
        scores.append((psnr(rgb, dataset.images[i]), ssim(rgb, dataset.images[i])))
    return tuple(float(np.mean(s)) for s in zip(*scores)) if scores else (float("nan"), float("nan"))


def measure(model: Model, opt: Adam, dataset: Dataset, background, epoch: int, elapsed: float,
            tally: EpochTally, n_rays: int) -> Metrics:
    """Held-out metrics of the current parameters, with the epoch's training rates (epoch is 1-based)."""
    model.field.load(opt)
    value_psnr, value_ssim = evaluate_views(model.field, dataset, background_color(opt, background),
                                            model.cfg.render.chunk_rays)
    seconds = max(tally.seconds, 1e-9)
    return Metrics(epoch, value_psnr, value_ssim, tally.loss / tally.rays, elapsed, tally.rays / seconds,
                   tally.samples / seconds, model.grid_res, tally.colors / tally.rays,
                   epoch_fraction=tally.rays / n_rays)


@dataclass
class FitRun:
    """A fit in progress: what it trains, and where it stands. epoch: epochs finished; step: steps taken;
    elapsed: training seconds before the epoch in progress, whose sums are ``tally``; batch_rays: rays per
    step (rays.batch_size of the epoch's rays and cfg.fit.batch_rays); on_step: called with the run after
    every step (a watcher: radiance.view.live), outside the training time."""

    model: Model
    opt: Adam
    scene: Scene
    dataset: Dataset
    rays: TrainRays
    background: str | tuple[float, float, float]
    steps: Steps
    batch_rays: int
    run_dir: Path
    epoch: int = 0
    step: int = 0
    elapsed: float = 0.0
    tally: EpochTally = field(default_factory=EpochTally)
    records: list[Metrics] = field(default_factory=list)
    on_step: Callable[[FitRun], None] | None = None

    def measure(self, epoch: int, elapsed: float) -> Metrics:
        return measure(self.model, self.opt, self.dataset, self.background, epoch, elapsed, self.tally,
                       self.rays.count)

    def train(self, stop: StopRequest, progress: bool) -> None:
        """Train until cfg.fit.epochs, the budget or a stop signal (Interrupted, once the partial epoch is
        saved)."""
        cfg = self.model.cfg
        budget_s = cfg.fit.budget_minutes * 60.0
        bar = tqdm(total=self.steps.total, initial=self.step, unit="step", disable=not progress, dynamic_ncols=True)
        stopped = budget_s > 0 and self.elapsed + self.tally.seconds >= budget_s
        while self.epoch < cfg.fit.epochs and not stopped:
            first = self.step
            reason = self.train_epoch(bar, stop, budget_s)
            if self.step > first:  # nothing done, nothing to save
                self.close_epoch(bar, reason)
            stopped = reason is not None
        bar.close()
        if stop.signum:
            raise Interrupted(stop.signum)

    def train_epoch(self, bar, stop: StopRequest, budget_s: float) -> str | None:
        """The steps left of the epoch in progress; None when it ran to its end, else why it stopped
        ("budget" or "interrupted")."""
        model, opt, rays, fc = self.model, self.opt, self.rays, self.model.cfg.fit
        perm = mi.UInt32(np.random.default_rng([fc.seed, self.epoch]).permutation(rays.count).astype(np.uint32))
        # the last held-out PSNR, once there is one
        held_out = f" psnr {self.records[-1].psnr:.2f}" if self.records else ""
        for start in range(self.tally.rays, rays.count, self.batch_rays):
            if stop.signum:
                return "interrupted"
            t_step = time.perf_counter()
            model.before_step(opt, self.step, self.steps)
            n = min(self.batch_rays, rays.count - start)
            set_learning_rates(opt, model, self.step / self.steps.total)
            loss, out = train_step(model, opt, rays, perm, start, n, self.step, self.background)
            self.step += 1
            model.after_step(opt, self.step, self.steps)
            loss_value = float(loss.numpy()[0])  # already evaluated with the step: a plain copy
            self.tally.add(n, loss_value, out)
            self.tally.seconds += time.perf_counter() - t_step
            bar.set_postfix_str(f"epoch {self.epoch + 1} loss {loss_value:.4f}{held_out} "
                                f"{self.tally.rays / self.tally.seconds / 1e3:.2f}k rays/s", refresh=False)
            bar.update(1)
            if self.on_step is not None:
                self.on_step(self)
            if budget_s > 0 and self.elapsed + self.tally.seconds >= budget_s:
                return "budget"  # a clean stop: the partial epoch is evaluated and checkpointed
            if fc.eval_every and self.step % fc.eval_every == 0 and start + n < rays.count:
                self.records.append(self.measure(self.epoch + 1, self.elapsed + self.tally.seconds))
                last_psnr = self.records[-1].psnr
                write_metrics(self.run_dir, self.records)
        return None

    def close_epoch(self, bar, reason: str | None) -> None:
        """Measure the epoch (or the part of it done), checkpoint it, record it, print its line."""
        self.epoch += 1
        self.elapsed += self.tally.seconds
        r = self.measure(self.epoch, self.elapsed)
        # Checkpoint first, then its record: a kill or a full disk between the two writes leaves a checkpoint
        # whose record is missing, which a resume measures again from the checkpoint (its tally holds the
        # epoch's sums), and never a record of an epoch that has no checkpoint.
        save_checkpoint(checkpoint_path(self.run_dir, self.epoch), self.model, self.opt, self.epoch, self.step,
                        self.elapsed, self.tally, self.scene)
        write_text(self.run_dir / "config.json", self.model.cfg.to_json())  # with what the model chose (its box)
        self.records.append(r)
        write_metrics(self.run_dir, self.records)
        self.tally = EpochTally()
        notes = {"budget": f"  (budget reached at {r.epoch_fraction:.0%} of the epoch)",
                 "interrupted": f"  (interrupted at {r.epoch_fraction:.0%} of the epoch)"}
        bar.write(f"epoch {self.epoch:3d}  psnr {r.psnr:6.2f} dB  ssim {r.ssim:.4f}  loss {r.loss:.5f}"
                  f"  train {self.elapsed:7.1f} s  {r.rays_per_s / 1e3:.2f}k rays/s  {self.model.label}"
                  + notes.get(reason, ""))


def resumed(run: FitRun) -> FitRun:
    """``run`` (fresh, over the dataset) moved to the run folder's newest checkpoint: its model, optimizer,
    counters and records. A checkpoint whose record is missing (a kill between the two writes) is measured
    again; a cut-short epoch is left in progress, to be finished."""
    epoch = latest_epoch(run.run_dir)
    path = checkpoint_path(run.run_dir, epoch)
    state = load_checkpoint(path)
    if has_scene(state):  # placed as the fit first placed it, whatever the dataset now says
        run.scene, run.model = model_at(run.model.cfg, state, None)
    run.opt = restore(run.model, state, run.background, path)
    run.epoch, run.step, run.elapsed = epoch, int(state["step"]), float(state["elapsed_s"])
    run.records = [r for r in read_metrics(run.run_dir)
                   if r.epoch < epoch or (r.epoch == epoch and r.elapsed_s <= run.elapsed)]
    tally = EpochTally.from_state(state)
    if tally is None:  # written before checkpoints held their tallies: always after its record, a whole epoch
        return run
    run.tally = tally
    if not any(r.epoch == epoch and r.elapsed_s == run.elapsed for r in run.records):
        run.records.append(run.measure(epoch, run.elapsed))
        write_metrics(run.run_dir, run.records)
    if tally.rays < run.rays.count:
        run.epoch, run.elapsed = epoch - 1, run.elapsed - tally.seconds
    else:
        run.tally = EpochTally()
    return run


def fit(dataset: Dataset, cfg: RunConfig, run_dir: Path, resume: bool = False, progress: bool = True,
        on_step: Callable[[FitRun], None] | None = None) -> FitResult:
    """Fit cfg.model to ``dataset`` for cfg.fit.epochs epochs (or cfg.fit.budget_minutes of training),
    writing everything into run_dir; ``on_step(run)`` after every step (FitRun.on_step). Training time
    (Metrics.elapsed_s) excludes evaluations."""
    run_dir = Path(run_dir)
    if len(dataset.train) == 0:
        raise InputError(f"{dataset.root}: no training views")
    scene = scene_of(dataset)
    rays = training_rays(dataset)
    cfg = resolve_config(replace(cfg, fit=replace(cfg.fit, epochs=fit_epochs(cfg.fit.epochs, rays.count))), scene)
    model = build_model(cfg, scene)
    background = resolve_background(cfg, scene)
    batch = batch_size(rays.count, cfg.fit.batch_rays)
    per_epoch = math.ceil(rays.count / batch)
    steps = Steps(per_epoch, per_epoch * cfg.fit.epochs)
    with folder_lock(run_dir), stop_requests() as stop:
        if latest_epoch(run_dir) and not resume:
            raise InputError(f"{run_dir} already holds a fit ({run_dir / 'ckpt'}); continue it with "
                             f"`radiance fit --resume {run_dir}` or choose another --out")
        opt = make_optimizer(model, model.field.initial_params(), background, len(dataset.train))
        run = FitRun(model, opt, scene, dataset, rays, background, steps, batch, run_dir, on_step=on_step)
        if resume and latest_epoch(run_dir):
            run = resumed(run)
        write_text(run_dir / "config.json", cfg.to_json())
        run.train(stop, progress)
    return FitResult(run_dir, tuple(run.records))
