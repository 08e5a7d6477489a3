"""The files a report is made from, read into typed records. Every number of the report comes from these
(means are of values listed there; the scene frame is the one ``radiance.frame`` derives from the dataset's
files, as the fit did); none comes from a model:

- RUN/config.json and RUN/metrics.json (``radiance fit``); RUN/render/test/index.json, its PNGs and
  RUN/render/orbit.gif (``radiance render``);
- the dataset folder that config.json names (``data``): its images and cameras (``radiance.data.dataset``),
  manifest.json's bbox (``radiance synth``), poses_bounds.npy (near/far), and when ``radiance poses`` made
  it: sparse/0/*.bin (cameras, 3D points), colmap/stages.json (registration, models, photos left out,
  reprojection error), colmap/features.args.json (every readable photo) and colmap/input/ (those photos);
- COMPARE/summary.json (the models' table), COMPARE/summary.md and COMPARE/*.png (its figures: PSNR against
  time, views side by side) and the run folders COMPARE/<model>/ (``radiance compare``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from radiance.errors import InputError


def read_json(path: Path, what: str):
    """The JSON value in ``path``; InputError naming the file and ``what`` to do when it is unreadable."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path} is not readable JSON ({type(exc).__name__}); {what}") from None


@dataclass(frozen=True)
class RunFiles:
    """One fitted run as its files hold it. config: config.json; metrics: metrics.json's records (by
    epoch); views: render/test/index.json or None; label: the model's name in a comparison."""

    folder: Path
    label: str
    config: dict
    metrics: list[dict]
    views: dict | None


def read_run(folder: Path, label: str = "") -> RunFiles:
    """A run folder's files; InputError when config.json or metrics.json is missing, bad or empty."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder} does not exist; give a run folder (radiance fit --out RUN) or a "
                         f"comparison folder (radiance compare --out COMPARE)")
    if not (folder / "config.json").is_file():
        raise InputError(f"{folder} holds no config.json: it is neither a run folder (radiance fit) nor a "
                         f"comparison folder (summary.json from radiance compare)")
    config = read_json(folder / "config.json", "re-run `radiance fit`")
    if not isinstance(config, dict):
        raise InputError(f"{folder / 'config.json'} is not a run config (a JSON object); re-run `radiance fit`")
    path = folder / "metrics.json"
    records = read_json(path, "re-run `radiance fit`") if path.is_file() else []
    if not isinstance(records, list) or not records or not all(isinstance(r, dict) and "epoch" in r
                                                               for r in records):
        raise InputError(f"{folder} has no metrics ({path.name} missing or empty): the fit has not finished "
                         f"an epoch; run `radiance fit` (or `radiance fit --resume {folder}`) first")
    index = folder / "render" / "test" / "index.json"
    views = read_json(index, "re-run `radiance render`") if index.is_file() else None
    return RunFiles(folder, label or config.get("model", "grid"), config, sorted(records, key=lambda r: r["epoch"]),
                    views)


def read_sources(src: Path) -> tuple[list[RunFiles], Path | None]:
    """(run folders, comparison folder or None) of a RUN or COMPARE folder; InputError otherwise."""
    if (src / "summary.json").is_file():
        summary = read_json(src / "summary.json", "re-run `radiance compare`")
        listed = summary.get("models") if isinstance(summary, dict) else None
        names = [m for m in listed if isinstance(m, str)] if isinstance(listed, list) else []
        folders = [src / m for m in names] or sorted(src.iterdir())  # compare's order of models, when it says
        runs = [read_run(d, d.name) for d in folders
                if d.is_dir() and (d / "config.json").is_file() and (d / "metrics.json").is_file()]
        if not runs:
            raise InputError(f"{src} has summary.json but no finished run folders (COMPARE/<model>/ with "
                             f"config.json and metrics.json); re-run `radiance compare`")
        return runs, src
    return [read_run(src)], None


def model_rows(summary) -> list[dict]:
    """One dict per model from summary.json: {"runs": {model: {...}}}, a list of records, {"models": [...]}
    or {model: {...}}."""
    models = summary.get("runs", summary.get("models", summary)) if isinstance(summary, dict) else summary
    if isinstance(models, dict) and models and all(isinstance(v, dict) for v in models.values()):
        models = [{"model": k, **v} for k, v in models.items()]
    return models if isinstance(models, list) and all(isinstance(r, dict) for r in models) else []


def load_data(run: RunFiles):
    """The run's dataset as the fit saw it (radiance.data.dataset.Dataset), or None when it cannot be read."""
    from radiance.data import load_dataset

    frame = run.config.get("frame") or {}
    try:
        return load_dataset(run.config["data"], downscale=run.config.get("downscale", 1),
                            holdout_every=run.config.get("holdout_every"), center=frame.get("center"),
                            radius=frame.get("radius"), up=frame.get("up"), masks=run.config.get("masks"))
    except (InputError, KeyError, TypeError, AttributeError):
        return None


@dataclass(frozen=True)
class PosesFiles:
    """What ``radiance poses`` left in SCENE. photos: every readable photo (names); photo_dir: where they
    are; registered: the model's photos; dropped/other_models: from colmap/stages.json; reproj_px: mean
    reprojection error (px) or None; points: (P, 3) float64 world points; cameras: registered Camera list."""

    photos: tuple[str, ...]
    photo_dir: Path
    registered: tuple[str, ...]
    dropped: tuple[str, ...]
    other_models: tuple[tuple[str, ...], ...]
    matcher: str | None
    reproj_px: float | None
    points: np.ndarray
    cameras: list


def read_poses(scene: Path) -> PosesFiles | None:
    """SCENE's COLMAP files (see the module docstring), or None when it has no readable sparse/0.

    Registration details need colmap/stages.json and features.args.json (``radiance poses`` writes both);
    without them only the model's own photos and points are known.
    """
    from radiance.poses import load_sparse_model

    scene = Path(scene)
    try:
        model = load_sparse_model(scene / "sparse" / "0")
    except InputError:
        return None
    stages, args = scene / "colmap" / "stages.json", scene / "colmap" / "features.args.json"
    done = read_json(stages, "re-run `radiance poses`") if stages.is_file() else {}
    args = read_json(args, "re-run `radiance poses`") if args.is_file() else {}
    done, args = (d if isinstance(d, dict) else {} for d in (done, args))
    try:
        photos = tuple(args.get("names", ()))
        mapped = done.get("map", {}).get("result", {})
        models = mapped.get("models", [])
        others = tuple(tuple(m["names"]) for m in models[1:])
        dropped, reproj = tuple(mapped.get("dropped", ())), float(models[0]["reproj"]) if models else None
        matcher = done.get("match", {}).get("result", {}).get("matcher")
    except (AttributeError, KeyError, TypeError, ValueError, IndexError):  # another layout: model facts only
        photos, others, dropped, reproj, matcher = (), (), (), None, None
    # The photos as COLMAP read them: its working copies, or the folder it read in place (imgs2poses.py).
    dirs = [scene / "colmap" / "input"] + ([Path(args["image_dir"])] if isinstance(args.get("image_dir"), str) else [])
    photo_dir = next((d for d in dirs if photos and all((d / n).is_file() for n in photos)), None)
    if photo_dir is None:
        photos, photo_dir = tuple(model.names), scene / "images"
    return PosesFiles(photos, photo_dir, tuple(model.names), dropped, others, matcher, reproj, model.points,
                      list(model.cameras))
