"""Photos -> COLMAP -> a posed scene folder: ``run_poses`` (``radiance poses PHOTOS --out SCENE``).

Stages: read (decode every photo; EXIF orientation applied in a working copy, unreadable files skipped by
name: ``photos``); features (SIFT), match (a walk with its neighbours, an unordered set exhaustively:
``matching``), map and undistort, each in a child process (``colmap_stages``, started by
``stage_runner``); write (images_{2,4,8}, poses_bounds.npy, transforms.json: ``dataset_files``). A stage
is reused when nothing it depends on changed (``cache``); ``scene_folder`` keeps every write inside SCENE's
own entries, and refuses before any work where it cannot.

Bad photos. Fewer than 5 photos, an empty or missing folder, or an output it may not write fail before any
work. Photos that do not register are named and left out of images/ and of every pose file. When fewer
than 60% of the readable photos (or fewer than 5) register, the run stops and names them: usual causes
are blur, too little overlap, a plain background, moving objects. Several models: the largest is kept,
the photos of the others are named. Under 20 registered photos is a warning (fields need more views).
"""

from __future__ import annotations

import shutil
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from radiance.errors import InputError
from radiance.files import os_error
from radiance.poses import matching
from radiance.poses.cache import StageCache, fingerprint
from radiance.poses.dataset_files import install_model, write_outputs
from radiance.poses.model import consecutive_rotation_jumps, llff_poses_bounds, load_sparse_model
from radiance.poses.photos import MIN_PHOTOS, Photo, check_sizes, list_photo_files, read_photos, stage_inputs
from radiance.poses.progress import say
from radiance.poses.scene_folder import check_scene, claim, clear_outputs
from radiance.poses.stage_runner import run_stage

MIN_REGISTERED_FRACTION = 0.6  # fewer registered than this (or fewer than MIN_PHOTOS): stop
INIT_MIN_TRI_ANGLE = 4.0  # degrees; LLFF's value (COLMAP's default 16 fails on hand-held walks)
UNRELIABLE_ERROR_RATIO = 3.0  # see colmap_stages.drop_unreliable


@dataclass(frozen=True)
class PosesOptions:
    """Settings of ``run_poses``. max_size: longest side (px) SIFT sees; overlap: sequential window.

    Defaults measured on the beer walk (benchmarks/poses_speed.py, 2 shared cores): every size from 640 to
    1600 px registers all 71 frames without a fold when matching is sequential; the time falls from ~98 s
    (1600) to ~67 s (1024), ~46 s (800) and ~32 s (640), while the poses drift from the full-resolution
    solution by a median 0.35 deg / 0.6% (1024), 0.55 deg / 1.0% (800) and 0.72 deg / 1.5% (640). 1024 is
    the fastest size that stays within the project's own accuracy bar (0.5 deg, 1%) of full resolution.
    8192 features is COLMAP's default and rarely binds at 1024 px (4096 was no faster).
    guided: exhaustive matching (unordered photo sets) is COLMAP's guided matching: a pair whose geometry
    passed verification is matched again under that geometry, which keeps matches the ratio test threw
    away. The lowest views of the rendered thin scene, 24-29 degrees from their nearest views, register
    only with it (benchmarks/poses_accuracy.py). The price, on the rendered table (60 views, all register
    either way): matching 79 s against 42 s, median error 0.12 deg / 0.28% against 0.06 deg / 0.13% (looser
    matches: 0.78 against 0.35 px reprojection error). Sequences (frames of a walk) are never guided: on the
    beer walk it added 24% to the time and points on the repeating floor tiles that pulled the near bound
    from 2.5 to 0.66 units, and neighbouring frames need no help.
    """

    matcher: str = "auto"  # auto | exhaustive | sequential
    guided: bool = True
    max_size: int = 1024
    max_features: int = 8192
    single_camera: bool = True
    force: bool = False
    overlap: int = 10
    num_threads: int = -1
    seed: int = 0


@dataclass(frozen=True)
class PosesResult:
    """What ``run_poses`` made. names: registered photos (sorted); bounds: (N, 2) near/far, world units;
    jumps_deg: (N-1,) rotation between consecutive registered photos; stage_seconds: (stage, s) pairs."""

    scene: Path
    found: int
    ignored: tuple[str, ...]
    skipped: tuple[tuple[str, str], ...]
    names: tuple[str, ...]
    unregistered: tuple[str, ...]
    other_models: tuple[tuple[str, ...], ...]
    matcher: str
    n_points: int
    reproj_px: float
    bounds: np.ndarray
    jumps_deg: np.ndarray
    stage_seconds: tuple[tuple[str, float], ...]
    in_place: bool = False  # photos were SCENE/images itself (scripts/imgs2poses.py): left untouched
    sequence_fraction: float = 0.0  # share of consecutive photos (by name) that matched each other
    dropped: tuple[str, ...] = ()  # placed on too little, badly fitting evidence: left out as unreliable
    neighbour_fraction: float = 0.0  # share of photos whose best match is the next or previous photo

    @property
    def is_sequence(self) -> bool:
        """Whether the photos behave like frames of a walk or video (consecutive ones overlap)."""
        return matching.is_sequence(self.sequence_fraction, self.neighbour_fraction)

    def folds(self) -> list[tuple[str, str, float]]:
        """(photo, next photo, degrees) for every consecutive turn above matching.FOLD_DEG."""
        return matching.folds(self.names, self.jumps_deg)


@dataclass(frozen=True)
class _Intake:
    """The photos of one run: decoded (sorted by name), non-image files ignored, unreadable ones skipped
    ((name, why)), and whether they are SCENE/images itself."""

    photos: list[Photo]
    ignored: list[str]
    skipped: list[tuple[str, str]]
    in_place: bool


def run_poses(photos_dir, scene, opts: PosesOptions = PosesOptions()) -> PosesResult:
    """Photos -> COLMAP model -> an LLFF / transforms.json / COLMAP dataset folder ``scene``.

    Writes scene/sparse/0/*.bin (PINHOLE), scene/images/ (undistorted, registered photos only),
    scene/images_{2,4,8}/ (PNG), scene/poses_bounds.npy (LLFF, rows by name) and scene/transforms.json;
    COLMAP's database, log and intermediate models live in scene/colmap/. Finished stages are reused
    when nothing they depend on changed; ``opts.force`` starts over. Raises InputError on bad input
    (before any work where it can be told up front), when too few photos register, and when the disk
    fills up; StageError when a COLMAP stage fails on good input.
    """
    photos_dir, scene = Path(photos_dir), Path(scene)
    _check_options(opts)
    times: list[tuple[str, float]] = []
    intake = _timed(times, "read", lambda: _prepare(photos_dir, scene))
    try:
        return _pose(photos_dir, scene, intake, opts, times)
    except OSError as exc:  # radiance.files turns its own; this catches any other write
        raise os_error(exc, exc.filename or scene) from None


def _check_options(opts: PosesOptions) -> None:
    """InputError for a setting no stage can run with."""
    if opts.matcher not in matching.MATCHERS:
        raise InputError(f"unknown matcher {opts.matcher!r}; use auto, exhaustive or sequential")
    if opts.max_size < 100:
        raise InputError(f"--max-size {opts.max_size} is too small for SIFT; use 100 px or more (default 1024)")
    if opts.overlap < 1 or opts.max_features < 1:
        raise InputError(f"overlap ({opts.overlap}) and max_features ({opts.max_features}) must be at least 1")


def _prepare(photos_dir: Path, scene: Path) -> _Intake:
    """Checks that need no work (folder, count, where the output goes), then decodes every photo."""
    files, ignored = list_photo_files(photos_dir)
    in_place = check_scene(photos_dir, scene)
    photos, skipped = read_photos(files)
    for name, why in skipped:
        say(f"skipping {photos_dir / name}: unreadable ({why})")
    if len(photos) < MIN_PHOTOS:
        raise InputError(f"{photos_dir} has only {len(photos)} readable photos; structure-from-motion needs "
                         f"at least {MIN_PHOTOS}")
    check_sizes(photos)
    if in_place and any(p.orientation != 1 for p in photos):
        odd = next(p.name for p in photos if p.orientation != 1)
        raise InputError(f"{photos_dir / odd} is EXIF-rotated, so images/ cannot be used in place; "
                         f"run `radiance poses PHOTOS --out SCENE` on a separate photos folder")
    return _Intake(photos, ignored, skipped, in_place)


def _timed(times: list, stage: str, fn: Callable):
    """``fn()``, its wall time appended to ``times`` as (stage, seconds)."""
    t = time.perf_counter()
    out = fn()
    times.append((stage, time.perf_counter() - t))
    return out


def _cached(cache: StageCache, times: list, stage: str, key: str, fn: Callable[[], dict | None],
            outputs_exist: bool = True, invalidates: tuple[str, ...] = ()) -> dict:
    """``stage``'s recorded result when ``key`` is unchanged and its outputs exist; else ``fn()``, timed,
    and recorded. Its record (and those of ``invalidates``) is dropped first: a failure leaves none."""
    done = cache.finished(stage, key)
    if done is not None and outputs_exist:
        return done
    cache.forget(stage, *invalidates)
    result = _timed(times, stage, fn) or {}
    cache.mark(stage, key, result)
    return result


def _pose(photos_dir: Path, scene: Path, intake: _Intake, opts: PosesOptions, times: list) -> PosesResult:
    """Everything after the checks: the SfM stages, then the dataset files."""
    if opts.force:
        clear_outputs(scene, intake.in_place)
    claim(scene)
    work = scene / "colmap"
    cache = StageCache(work)
    image_dir = photos_dir if intake.in_place else work / "input"
    if not intake.in_place:
        stage_inputs(intake.photos, image_dir)
    names = [p.name for p in intake.photos]
    common = {"database": str(work / "database.db"), "image_dir": str(image_dir), "names": names,
              "num_threads": opts.num_threads}
    key, matched, mapped = _sfm(intake.photos, common, work, cache, opts, intake.in_place, times)
    models = mapped["models"]
    best = models[0] if models else {"names": [], "points": 0, "reproj": float("nan"), "dir": ""}
    _check_registered(photos_dir, names, best["names"], work / "log.txt")
    key = fingerprint(key, "undistort")
    _cached(cache, times, "undistort", key, lambda: install_model(
        best["dir"], image_dir, scene, work, intake.in_place, opts.num_threads, len(best["names"])),
        (scene / "sparse" / "0" / "images.bin").exists(), invalidates=("write",))
    model = load_sparse_model(scene / "sparse" / "0")
    rows = llff_poses_bounds(model)
    key = fingerprint(key, "write")
    _cached(cache, times, "write", key, lambda: write_outputs(scene, model, rows),
            all((scene / f).exists() for f in ("poses_bounds.npy", "transforms.json")))
    registered = set(model.names)
    # COLMAP may register a photo in more than one model: a separate model names only what the kept one lacks
    others = [tuple(n for n in m["names"] if n not in registered) for m in models[1:]]
    return PosesResult(scene, len(intake.photos) + len(intake.skipped), tuple(intake.ignored),
                       tuple(intake.skipped), tuple(model.names), tuple(n for n in names if n not in registered),
                       tuple(o for o in others if o), matched["matcher"], int(len(model.points)),
                       float(best["reproj"]), rows[:, 15:17].copy(), consecutive_rotation_jumps(model.cameras),
                       tuple(times), intake.in_place, float(matched.get("sequence_fraction", 0.0)),
                       tuple(mapped.get("dropped", ())), float(matched.get("neighbour_fraction", 0.0)))


def _sfm(photos: list[Photo], common: dict, work: Path, cache: StageCache, opts: PosesOptions, in_place: bool,
         times: list) -> tuple[str, dict, dict]:
    """Features, matching and mapping, each reused when its fingerprint (inputs + settings) is unchanged.

    Returns the mapping stage's fingerprint and the match and map stages' results."""
    n = len(photos)
    # No distortion term in place (images/ must fit as they are) or per photo (undistorting each photo
    # with its own distortion would give each its own size, and a dataset has one).
    camera_model = "SIMPLE_PINHOLE" if in_place or not opts.single_camera else "SIMPLE_RADIAL"
    key = fingerprint([(p.name, p.size, p.orientation, p.path.stat().st_size, p.path.stat().st_mtime_ns)
                       for p in photos], camera_model, opts.single_camera, opts.max_size, opts.max_features)

    database = [work / f for f in ("database.db", "database.db-wal", "database.db-shm")]

    def features() -> dict:
        _remove(database)
        with _removed_on_failure(database):
            return run_stage("features", {**common, "max_size": opts.max_size, "max_features": opts.max_features,
                                          "camera_model": camera_model, "single_camera": opts.single_camera}, work, n)

    def mapping() -> dict:
        _remove([work / "sparse"])
        with _removed_on_failure([work / "sparse"]):
            return run_stage("map", {**common, "out": str(work / "sparse"), "init_min_tri_angle": INIT_MIN_TRI_ANGLE,
                                     "unreliable_error_ratio": UNRELIABLE_ERROR_RATIO, "seed": opts.seed}, work, n)

    _cached(cache, times, "features", key, features)
    key = fingerprint(key, opts.matcher, opts.overlap, opts.guided, matching.SEQUENCE_FRACTION,
                      matching.NEIGHBOUR_FRACTION)
    matched = _cached(cache, times, "match", key, lambda: run_stage("match", {
        **common, "matcher": opts.matcher, "overlap": opts.overlap, "guided": opts.guided,
        "min_inliers": matching.MIN_INLIERS}, work, n))
    key = fingerprint(key, opts.seed, INIT_MIN_TRI_ANGLE, UNRELIABLE_ERROR_RATIO)
    mapped = _cached(cache, times, "map", key, mapping)
    return key, matched, mapped


def _remove(paths: list[Path]) -> None:
    """Delete files and folders of radiance's own working tree (SCENE/colmap), where they exist."""
    for p in paths:
        if p.is_dir():
            shutil.rmtree(p)
        else:
            p.unlink(missing_ok=True)


@contextmanager
def _removed_on_failure(paths: list[Path]) -> Iterator[None]:
    """Delete ``paths`` when the block fails or is interrupted: a stage's half-written working files
    would only take space (a full disk) until the stage runs again."""
    try:
        yield
    except BaseException:
        _remove(paths)
        raise


def _check_registered(photos_dir: Path, names: list[str], registered: list[str], log: Path) -> None:
    """Stop with one line when too few photos registered: under 60% of them, or under MIN_PHOTOS."""
    need = max(MIN_PHOTOS, int(np.ceil(MIN_REGISTERED_FRACTION * len(names))))
    if len(registered) >= need:
        return
    failed = [n for n in names if n not in set(registered)]
    shown = ", ".join(failed[:8]) + (f" and {len(failed) - 8} more" if len(failed) > 8 else "")
    raise InputError(f"only {len(registered)} of {len(names)} photos in {photos_dir} could be placed (need "
                     f"{need}); not placed: {shown}. Usual causes: blur, too little overlap between "
                     f"neighbouring photos, a plain or shiny background, moving objects (COLMAP log: {log})")
