"""``radiance run PHOTOS --out SCENE``: poses -> fit -> render -> report, skipping stages that are up to date.

Layout: SCENE is the posed dataset (``radiance poses``), SCENE/run_<model>/ the run folder (``radiance
fit`` and ``radiance render``), SCENE/report.html with report.md and report_files/ (``radiance report``).
SCENE/run_state.json records the command line each stage last ran with.

A stage is up to date when it finished with the same command line, its outputs all exist, and the oldest
of them is newer than the newest of its inputs. Otherwise it runs, its outputs become newer than the
next stage's inputs, and so that stage runs too. A fit interrupted part-way (or extended with a larger
--epochs) is resumed from its last checkpoint when nothing else changed; any other change fits afresh.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from radiance.errors import InputError

STATE = "run_state.json"


@dataclass(frozen=True)
class Stage:
    """One step: its name, the ``radiance`` command line it runs, and the files it reads and writes.

    inputs: files, or folders standing for themselves and every file inside them; outputs: files.
    """

    name: str
    argv: tuple[str, ...]
    inputs: tuple[Path, ...]
    outputs: tuple[Path, ...]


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
    """SCENE/run_state.json: {stage: {"argv": [...], "done": bool}}, rewritten atomically."""

    def __init__(self, scene: Path):
        self.path = scene / STATE
        try:
            self.data = json.loads(self.path.read_text()) if self.path.is_file() else {}
        except ValueError:
            self.data = {}  # unreadable bookkeeping: every stage simply runs again

    def matches(self, stage: Stage) -> bool:
        entry = self.data.get(stage.name, {})
        return entry.get("done", False) and entry.get("argv") == list(stage.argv)

    def mark(self, stage: Stage, done: bool) -> None:
        self.data[stage.name] = {"argv": list(stage.argv), "done": done}
        tmp = self.path.with_name(f".{STATE}.tmp")
        tmp.write_text(json.dumps(self.data, indent=1))
        os.replace(tmp, self.path)


@dataclass(frozen=True)
class RunOptions:
    """What ``radiance run`` was asked for. poses_flags / fit_flags / render_flags: extra command-line
    words for those stages; res: longest side (px) of the training images, or None; epochs: None = the
    preset's own."""

    photos: Path
    scene: Path
    model: str | None = None
    epochs: int | None = None
    res: int | None = None
    poses_flags: tuple[str, ...] = ()
    fit_flags: tuple[str, ...] = ()
    render_flags: tuple[str, ...] = ()
    progress: bool = True

    @property
    def run_dir(self) -> Path:
        return self.scene / f"run_{self.model or 'grid'}"


def poses_stage(o: RunOptions) -> Stage:
    from radiance.poses.sfm import list_photo_files

    photos, _ = list_photo_files(o.photos)  # InputError (one line) for a missing or empty folder
    outs = [o.scene / "sparse" / "0" / f for f in ("cameras.bin", "images.bin", "points3D.bin")]
    return Stage("poses", ("poses", str(o.photos), "--out", str(o.scene), *o.poses_flags),
                 (o.photos, *photos), (*outs, o.scene / "poses_bounds.npy", o.scene / "transforms.json"))


def downscale_for(scene: Path, res: int) -> int:
    """Whole-number downscale that brings SCENE/images' longest side to at most ``res`` pixels."""
    from PIL import Image

    folder = scene / "images"
    first = min((p for p in folder.iterdir() if p.is_file()), default=None) if folder.is_dir() else None
    if first is None:
        raise InputError(f"{scene / 'images'} holds no images; re-run `radiance poses`")
    with Image.open(first) as im:
        longest = max(im.size)
    return max(1, -(-longest // res))


def configured_epochs(run_dir: Path) -> int | None:
    """fit.epochs of RUN/config.json, or None when there is none."""
    try:
        return int(json.loads((run_dir / "config.json").read_text())["fit"]["epochs"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def fit_stage(o: RunOptions, poses: Stage) -> Stage:
    extra = list(o.fit_flags)
    if o.res is not None:
        extra += ["--downscale", str(downscale_for(o.scene, o.res))]
    if o.model is not None:
        extra += ["--model", o.model]
    if o.epochs is not None:
        extra += ["--epochs", str(o.epochs)]
    epochs = o.epochs or configured_epochs(o.run_dir) or 0
    if any(f.startswith("--budget") for f in o.fit_flags):  # a budget may stop the fit before its last epoch
        epochs = latest_epoch(o.run_dir)
    outs = (o.run_dir / "metrics.json", o.run_dir / "config.json", o.run_dir / "ckpt" / f"epoch_{epochs:03d}.npz")
    return Stage("fit", ("fit", str(o.scene), "--out", str(o.run_dir), *extra), (*poses.outputs, o.scene / "images"),
                 outs)


def render_stage(o: RunOptions, fit: Stage) -> Stage:
    outs = [o.run_dir / "render" / "test" / "index.json"]
    if "--no-orbit" not in o.render_flags:
        outs.append(o.run_dir / "render" / "orbit.gif")
    return Stage("render", ("render", str(o.run_dir), *o.render_flags), fit.outputs, tuple(outs))


def report_stage(o: RunOptions, poses: Stage, fit: Stage, render: Stage) -> Stage:
    html = o.scene / "report.html"
    return Stage("report", ("report", str(o.run_dir), "--out", str(html)),
                 (*poses.outputs, *fit.outputs, *render.outputs), (html, html.with_suffix(".md")))


def build_stage(name: str, o: RunOptions, poses: Stage) -> Stage:
    """The stage called ``name``. Built when its turn comes: fit's argv needs the posed images' size (--res)
    and its outputs the epoch count, which config.json holds once a fit has started."""
    if name == "poses":
        return poses
    fit = fit_stage(o, poses)
    if name == "fit":
        return fit
    render = render_stage(o, fit)
    return render if name == "render" else report_stage(o, poses, fit, render)


def latest_epoch(run_dir: Path) -> int:
    """Newest checkpoint epoch in RUN/ckpt (0 when none); fit.latest_epoch without importing drjit."""
    names = [p.stem for p in (run_dir / "ckpt").glob("epoch_*.npz")]
    return max((int(n[6:]) for n in names if n[6:].isdigit()), default=0)


def fit_plan(stage: Stage, state: State, o: RunOptions) -> tuple[str, tuple[str, ...]]:
    """('skip' | 'resume' | 'fresh', argv to run). Resume needs the same command line (but --epochs), an
    unchanged dataset since the fit began (config.json) and a target no smaller than the checkpoints."""
    if state.matches(stage) and is_fresh(stage):
        return "skip", stage.argv
    entry = state.data.get("fit", {})

    def without_epochs(argv):
        argv = list(argv)
        return argv[:argv.index("--epochs")] + argv[argv.index("--epochs") + 2:] if "--epochs" in argv else argv

    done = latest_epoch(o.run_dir)
    config = o.run_dir / "config.json"
    target = o.epochs or configured_epochs(o.run_dir) or 0
    if (done and without_epochs(entry.get("argv", [])) == without_epochs(stage.argv) and config.is_file()
            and newest_mtime(stage.inputs) <= config.stat().st_mtime_ns and target >= done):
        return "resume", ("fit", "--resume", str(o.run_dir), "--epochs", str(target),
                          *(["--no-progress"] if not o.progress else []))
    return "fresh", (*stage.argv, *(["--no-progress"] if not o.progress else []))


class Progress:
    """One display across the stages: a bar of finished stages on a terminal, plain lines elsewhere."""

    def __init__(self, total: int, enabled: bool):
        from tqdm import tqdm

        self.tqdm = tqdm
        self.bar = tqdm(total=total, desc="radiance run", unit="stage", position=0, leave=True, file=sys.stderr,
                        disable=not (enabled and sys.stderr.isatty()),
                        bar_format="{desc}: {n_fmt}/{total_fmt} stages |{bar:24}| {elapsed} {postfix}")
        self.total = total

    def say(self, k: int, name: str, text: str) -> None:
        self.bar.set_postfix_str(name, refresh=True)
        self.tqdm.write(f"[{k}/{self.total}] {name}: {text}", file=sys.stderr)

    def step(self) -> None:
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def run_pipeline(o: RunOptions, runner: Callable[[list[str]], int]) -> Path:
    """Run the stages that are out of date with ``runner(argv) -> exit status``; returns the report path.

    Raises InputError for bad input, or when a stage exits non-zero.
    """
    from radiance.cli import check_writable

    poses = poses_stage(o)  # a missing or empty PHOTOS fails here, before anything is written
    check_writable(o.scene)
    o.scene.mkdir(parents=True, exist_ok=True)
    state = State(o.scene)
    progress = Progress(4, o.progress)
    try:
        for k, name in enumerate(("poses", "fit", "render", "report"), start=1):
            stage = build_stage(name, o, poses)
            plan, argv = fit_plan(stage, state, o) if name == "fit" else \
                ("skip" if state.matches(stage) and is_fresh(stage) else "run", stage.argv)
            if plan == "skip":
                progress.say(k, name, "up to date, skipped")
                progress.step()
                continue
            if plan == "fresh":
                shutil.rmtree(o.run_dir, ignore_errors=True)  # the pipeline's own run folder: fit it anew
            if name == "render" and not o.progress:
                argv = (*argv, "--no-progress")
            progress.say(k, name, ("resuming: " if plan == "resume" else "running: ") + "radiance " + " ".join(argv))
            state.mark(stage, done=False)
            status = runner(list(argv))
            if status:
                raise InputError(f"stage {name} failed (exit status {status}); fix the error above and re-run")
            state.mark(stage, done=True)
            progress.step()
    finally:
        progress.close()
    return o.scene / "report.html"
