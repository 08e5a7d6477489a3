"""``radiance run PHOTOS --out SCENE``: poses -> fit -> render -> report, skipping stages that are up to date.

Layout: SCENE is the posed dataset (``radiance poses``), SCENE/run_<model>/ the run folder (``radiance
fit`` and ``radiance render``), SCENE/report.html with report.md and report_files/ (``radiance report``).
SCENE/run_state.json records the settings each stage last ran with: a JSON of its config (PosesOptions,
the RunConfig, the render options, the report's paths).

The fit's settings not given on the command line come from the default schedule (radiance.schedule): a
training resolution of about 500 px (coarser where an epoch would exceed a million rays), a 20-minute
budget, and the epochs that budget holds. The run holds
SCENE's lock (radiance.files.folder_lock) throughout, so a second ``radiance run`` on it is refused.

A stage is up to date when it finished with the same settings, its outputs all exist, and the oldest of
them is newer than the newest of its inputs. Otherwise it runs, its outputs become newer than the next
stage's inputs, and so that stage runs too. A fit interrupted part-way (or extended with a larger
epochs) is resumed from its last checkpoint when nothing else changed; any other change fits afresh. A
run_state.json of an older version (which recorded command lines) reads as out of date: every stage runs.
"""

from __future__ import annotations

import json
import logging
import sys
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from radiance.config import RunConfig
from radiance.errors import InputError
from radiance.files import folder_lock, write_text
from radiance.schedule import budget_epochs, default_downscale, fit_epochs, machine_gflops
from radiance.stages import clear_run, fit_summary, run_fit, run_render
from radiance.train.checkpoint_files import checkpoint_path, latest_epoch

if TYPE_CHECKING:
    from radiance.poses import PosesOptions

STATE = "run_state.json"
STAGES = ("poses", "fit", "render", "report")
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Stage:
    """One step: its name, the settings it runs with (JSON-ready), and the files it reads and writes.

    inputs: files, or folders standing for themselves and every file inside them; outputs: files.
    """

    name: str
    settings: dict
    inputs: tuple[Path, ...]
    outputs: tuple[Path, ...]


@dataclass(frozen=True)
class RenderOptions:
    """What the render stage is asked for (radiance.render.views.render_run); frames None: the run's own."""

    orbit: bool = True
    frames: int | None = None
    path: str = "auto"


@dataclass(frozen=True)
class RunOptions:
    """What ``radiance run`` was asked for. fit: the requested RunConfig (preset and flags); its data, and
    its downscale and epochs where asked for below, are filled in when the fit's turn comes (they need the
    posed images).

    res: the training images' longest side is at most this many pixels (a whole-number downscale);
    auto_downscale: the default schedule's downscale instead (radiance.schedule.default_downscale);
    auto_epochs: fit.epochs becomes the whole epochs that fit.budget_minutes holds at the rate expected on
    these cores (radiance.schedule.budget_epochs), at most the requested fit.epochs (0: the dataset's, fit_epochs).
    """

    photos: Path
    scene: Path
    poses: PosesOptions
    fit: RunConfig
    res: int | None = None
    auto_downscale: bool = False
    auto_epochs: bool = False
    render: RenderOptions = field(default_factory=RenderOptions)
    progress: bool = True

    @property
    def run_dir(self) -> Path:
        return self.scene / f"run_{self.fit.model}"


def as_settings(values: dict) -> dict:
    """``values`` as run_state.json gives them back (paths as text, tuples as lists), so they compare equal."""
    return json.loads(json.dumps(values, default=str))


def newest_mtime(paths) -> float:
    """Latest modification time (ns) of the files (and folders, and files inside folders) in ``paths``."""
    times = []
    for p in map(Path, paths):
        if p.is_dir():
            times.append(p.stat().st_mtime_ns)
            times += [f.stat().st_mtime_ns for f in p.rglob("*") if f.is_file()]
        elif p.exists():
            times.append(p.stat().st_mtime_ns)
    return max(times, default=0)


def oldest_mtime(paths) -> float | None:
    """Earliest modification time (ns) of ``paths`` (files), or None when one is missing."""
    times = []
    for p in map(Path, paths):
        if not p.is_file():
            return None
        times.append(p.stat().st_mtime_ns)
    return min(times, default=None)


def is_fresh(stage: Stage) -> bool:
    """Whether every output exists and is newer than every input."""
    oldest = oldest_mtime(stage.outputs)
    return oldest is not None and oldest >= newest_mtime(stage.inputs)


class State:
    """SCENE/run_state.json: {stage: {"settings": {...}, "done": bool}}, rewritten atomically."""

    def __init__(self, scene: Path):
        self.path = scene / STATE
        try:
            self.data = json.loads(self.path.read_text()) if self.path.is_file() else {}
        except ValueError:
            self.data = {}  # unreadable bookkeeping: every stage simply runs again

    def settings(self, name: str):
        """The settings ``name`` last ran with, or None (never ran, or an older version's record)."""
        return self.data.get(name, {}).get("settings")

    def matches(self, stage: Stage) -> bool:
        return self.data.get(stage.name, {}).get("done", False) and self.settings(stage.name) == stage.settings

    def mark(self, stage: Stage, done: bool) -> None:
        self.data[stage.name] = {"settings": stage.settings, "done": done}
        write_text(self.path, json.dumps(self.data, indent=1))


# ---------------------------------------------------------------- the stages

def poses_stage(o: RunOptions) -> Stage:
    from radiance.poses import input_files

    photos = input_files(o.photos)  # a video, or the photos (InputError for a missing or empty folder)
    outs = [o.scene / "sparse" / "0" / f for f in ("cameras.bin", "images.bin", "points3D.bin")]
    settings = as_settings({"photos": str(o.photos), "scene": str(o.scene), **asdict(o.poses)})
    return Stage("poses", settings, (o.photos, *photos),
                 (*outs, o.scene / "poses_bounds.npy", o.scene / "transforms.json"))


def longest_side(scene: Path) -> int:
    """The longest side in pixels of SCENE/images' first photo (the posed photos share one size)."""
    from PIL import Image

    folder = scene / "images"
    first = min((p for p in folder.iterdir() if p.is_file()), default=None) if folder.is_dir() else None
    if first is None:
        raise InputError(f"{scene / 'images'} holds no images; re-run `radiance poses`")
    with Image.open(first) as im:
        return max(im.size)


def downscale_for(scene: Path, res: int) -> int:
    """Whole-number downscale that brings SCENE/images' longest side to at most ``res`` pixels."""
    return max(1, -(-longest_side(scene) // res))


def fit_config(o: RunOptions) -> RunConfig:
    """The fit's RunConfig: the requested one on SCENE, its downscale from ``res`` or the default schedule,
    its epochs from the budget when asked (both need the posed images)."""
    from radiance.data import training_size

    cfg = replace(o.fit, data=str(o.scene.resolve()))
    if o.res is not None:
        cfg = replace(cfg, downscale=downscale_for(o.scene, o.res))
    elif o.auto_downscale:
        n_train, _, width, height = training_size(o.scene, 1, cfg.holdout_every)
        cfg = replace(cfg, downscale=default_downscale(max(width, height), n_train * width * height))
    if o.auto_epochs or not cfg.fit.epochs:
        n_train, _, width, height = training_size(o.scene, cfg.downscale, cfg.holdout_every)
        rays = n_train * width * height
        epochs = fit_epochs(cfg.fit.epochs, rays)
        if o.auto_epochs:
            kind = "grid+background" if cfg.model == "grid" else cfg.model  # photos: a background grid
            epochs = min(epochs, budget_epochs(rays, cfg.fit.budget_minutes, kind, machine_gflops(cfg.device)))
        cfg = replace(cfg, fit=replace(cfg.fit, epochs=epochs))
    return cfg


def fit_stage(o: RunOptions, poses: Stage, cfg: RunConfig) -> Stage:
    # a budget may stop the fit before its last epoch: the newest checkpoint is then the output
    epochs = latest_epoch(o.run_dir) if cfg.fit.budget_minutes > 0 else cfg.fit.epochs
    outs = (o.run_dir / "metrics.json", o.run_dir / "config.json", checkpoint_path(o.run_dir, epochs))
    return Stage("fit", as_settings(asdict(cfg)), (*poses.outputs, o.scene / "images"), outs)


def render_stage(o: RunOptions, fit: Stage) -> Stage:
    outs = [o.run_dir / "render" / "test" / "index.json"]
    if o.render.orbit:
        outs.append(o.run_dir / "render" / "orbit.gif")
    settings = as_settings({"run": str(o.run_dir), "device": o.fit.device, **asdict(o.render)})
    return Stage("render", settings, fit.outputs, tuple(outs))


def report_stage(o: RunOptions, poses: Stage, fit: Stage, render: Stage) -> Stage:
    html = o.scene / "report.html"
    return Stage("report", as_settings({"source": str(o.run_dir), "out": str(html)}),
                 (*poses.outputs, *fit.outputs, *render.outputs), (html, html.with_suffix(".md")))


def build_stage(name: str, o: RunOptions, poses: Stage, state: State) -> tuple[Stage, RunConfig | None]:
    """The stage called ``name`` (and for the later ones, the fit's RunConfig). Built when its turn comes:
    the fit's config needs the posed images' size (``res``)."""
    if name == "poses":
        return poses, None
    cfg = planned_epochs(fit_config(o), o, state.settings("fit"))
    fit = fit_stage(o, poses, cfg)
    if name == "fit":
        return fit, cfg
    render = render_stage(o, fit)
    return (render if name == "render" else report_stage(o, poses, fit, render)), cfg


def planned_epochs(cfg: RunConfig, o: RunOptions, recorded) -> RunConfig:
    """``cfg`` with the epochs the scene's fit was planned with (``recorded``: its settings in run_state.json)
    when they came from the budget at the machine's measured speed (auto_epochs) and nothing else changed:
    a rerun on busier or quieter cores keeps, resumes or skips the fit it made instead of planning another."""
    before = without_epochs(recorded)
    if not o.auto_epochs or before is None or before != without_epochs(as_settings(asdict(cfg))):
        return cfg
    return replace(cfg, fit=replace(cfg.fit, epochs=int(recorded["fit"]["epochs"])))


def without_epochs(settings) -> dict | None:
    """A fit's recorded settings but fit.epochs (a fit may be extended), or None when there are none."""
    if not isinstance(settings, dict) or not isinstance(settings.get("fit"), dict):
        return None
    return {**settings, "fit": {k: v for k, v in settings["fit"].items() if k != "epochs"}}


def fit_plan(stage: Stage, state: State, o: RunOptions, cfg: RunConfig) -> str:
    """'skip' | 'resume' | 'fresh'. Resume needs the same settings (but the epochs), an unchanged dataset
    since the fit began (config.json) and a target no smaller than the checkpoints."""
    if state.matches(stage) and is_fresh(stage):
        return "skip"
    done = latest_epoch(o.run_dir)
    config = o.run_dir / "config.json"
    if (done and without_epochs(state.settings("fit")) == without_epochs(stage.settings) and config.is_file()
            and newest_mtime(stage.inputs) <= config.stat().st_mtime_ns and cfg.fit.epochs >= done):
        return "resume"
    return "fresh"


# ---------------------------------------------------------------- running

class Progress:
    """One display across the stages: a bar of finished stages on a terminal, and a log line per stage."""

    def __init__(self, total: int, enabled: bool):
        from tqdm import tqdm

        self.bar = tqdm(total=total, desc="radiance run", unit="stage", position=0, leave=True, file=sys.stderr,
                        disable=not (enabled and sys.stderr.isatty()),
                        bar_format="{desc}: {n_fmt}/{total_fmt} stages |{bar:24}| {elapsed} {postfix}")
        self.total = total

    def say(self, k: int, name: str, text: str) -> None:
        self.bar.set_postfix_str(name, refresh=True)
        log.info(f"[{k}/{self.total}] {name}: {text}")

    def step(self) -> None:
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def run_stage(name: str, o: RunOptions, plan: str, cfg: RunConfig | None) -> str:
    """Run stage ``name`` (plan 'run', 'fresh' or 'resume'); returns its result line(s)."""
    if name == "poses":
        from radiance.poses import format_summary, run_poses

        return format_summary(run_poses(o.photos, o.scene, o.poses))
    if name == "fit":
        if plan == "resume":
            target = cfg.fit.epochs
            cfg = RunConfig.load(o.run_dir / "config.json")
            cfg.fit.epochs = target
        result = run_fit(cfg, o.run_dir, resume=plan == "resume", progress=o.progress, announce=log.info)
        return fit_summary(result, o.run_dir)
    if name == "render":
        out, metrics = run_render(o.run_dir, cfg.device, orbit=o.render.orbit, frames=o.render.frames,
                                  path=o.render.path, progress=o.progress)
        return f"{metrics}\nrenders written to {out}"
    from radiance.report import write_report

    html, md = write_report(o.run_dir, o.scene / "report.html")
    return f"report written to {html} (Markdown: {md})"


def describe(name: str, o: RunOptions, plan: str, cfg: RunConfig | None) -> str:
    """What stage ``name`` is about to do, in words."""
    if name == "poses":
        return f"running: {o.photos} -> {o.scene} ({o.poses.matcher} matching)"
    if name == "fit" and plan == "resume":
        return f"resuming: {o.run_dir} from epoch {latest_epoch(o.run_dir)} to {cfg.fit.epochs}"
    if name == "fit":
        budget = f", at most {cfg.fit.budget_minutes:g} minutes of training" if cfg.fit.budget_minutes > 0 else ""
        return f"running: {cfg.model} fit of {o.scene} into {o.run_dir}, {cfg.fit.epochs} epochs{budget}"
    return f"running: {o.run_dir} -> " + (str(o.run_dir / "render") if name == "render" else
                                          str(o.scene / "report.html"))


def run_pipeline(o: RunOptions) -> Path:
    """Run the stages that are out of date; returns the report path.

    Raises InputError for bad input (a stage's own InputError names the stage), and whatever a stage
    raises otherwise (StageError, radiance.errors.Interrupted); the stage is then left marked unfinished.
    """
    from radiance.poses import check_scene

    poses = poses_stage(o)  # a missing or empty PHOTOS fails here, before anything is written
    check_scene(o.photos, o.scene)  # so does an --out that poses would refuse (PHOTOS itself, others' files)
    with folder_lock(o.scene):  # the stages lock their own folders (SCENE/run_<model>), never SCENE
        run_stages(o, poses)
    return o.scene / "report.html"


def run_stages(o: RunOptions, poses: Stage) -> None:
    """Each stage in turn: skipped when up to date, else described, run and recorded in run_state.json."""
    state = State(o.scene)
    progress = Progress(len(STAGES), o.progress)
    try:
        for k, name in enumerate(STAGES, start=1):
            stage, cfg = build_stage(name, o, poses, state)
            if name == "fit":
                plan = fit_plan(stage, state, o, cfg)
            else:
                plan = "skip" if state.matches(stage) and is_fresh(stage) else "run"
            if plan == "skip":
                progress.say(k, name, "up to date, skipped")
                progress.step()
                continue
            if plan == "fresh":
                clear_run(o.run_dir, cfg.data, "radiance run")
            progress.say(k, name, describe(name, o, plan, cfg))
            state.mark(stage, done=False)
            try:
                log.info(run_stage(name, o, plan, cfg))
            except InputError as exc:
                raise InputError(f"stage {name}: {exc}") from exc
            state.mark(stage, done=True)
            progress.step()
    finally:
        progress.close()
