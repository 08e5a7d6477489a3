"""Photos -> COLMAP -> a posed scene folder: ``run_poses`` (``radiance poses PHOTOS --out SCENE``).

Stages: video (a video in: its sharpest frames into SCENE/frames, ``video``); read (decode every photo; EXIF
orientation applied in a working copy, unreadable files skipped by name: ``photos``); features (SIFT), match
(a walk with its neighbours, an unordered set exhaustively: ``matching``), map, bridge and remap (a walk the
sequential pass split or folded at a gap: ``bridge``), exhaustive (the last resort), loops and loop map (a
walk that passes the same views again, or was bridged: ``loops``) and undistort, each in a child process
(``colmap_stages``, started by ``stage_runner``, in the order of ``stage_chain``); write (images_{2,4,8},
poses_bounds.npy, transforms.json: ``dataset_files``). A stage is reused when nothing it depends on changed
(``cache``); ``scene_folder`` keeps every write inside SCENE's own entries, and refuses before any work where
it cannot.

Bad photos. Fewer than 5 photos, an empty or missing folder, or an output it may not write fail before any
work. Photos that do not register are named and left out of images/ and of every pose file. When fewer
than 60% of the readable photos (or fewer than 5) register, the run stops and names them: usual causes
are blur, too little overlap, a plain background, moving objects. Several models: the largest is kept,
the photos of the others are named. Under 20 registered photos is a warning (fields need more views).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from radiance.errors import InputError
from radiance.files import os_error
from radiance.poses import matching
from radiance.poses.cache import StageCache, fingerprint
from radiance.poses.dataset_files import install_model, write_outputs
from radiance.poses.loops import LoopCounts
from radiance.poses.model import consecutive_rotation_jumps, llff_poses_bounds, load_sparse_model
from radiance.poses.photos import MIN_PHOTOS, Photo, check_sizes, list_photo_files, read_photos, stage_inputs
from radiance.poses.progress import say
from radiance.poses.scene_folder import check_scene, claim, clear_outputs
from radiance.poses.options import PosesOptions
from radiance.poses.stage_chain import cached, need_registered, run_sfm, timed
from radiance.poses.video import VideoFrames, frames_from_video, is_video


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
    video: VideoFrames | None = None  # the photos are frames of this video (SCENE/frames)
    # each gap the sequential pass left (photo, next placed photo, turn in degrees the pairs matched across
    # it support or None, how many agree); see radiance.poses.bridge
    gaps: tuple[tuple[str, str, float | None, int], ...] = ()
    # what closing the walk's loops did, None when nothing was sought; see radiance.poses.loops
    loops: LoopCounts | None = None

    @property
    def is_sequence(self) -> bool:
        """Whether the photos behave like frames of a walk or video (consecutive ones overlap)."""
        return matching.is_sequence(self.sequence_fraction, self.neighbour_fraction)

    def folds(self) -> list[tuple[str, str, float]]:
        """(photo, next photo, degrees) for every consecutive turn above matching.FOLD_DEG, and every turn
        across a gap that its bridging pairs do not support (``matching.folds``)."""
        return matching.folds(self.names, self.jumps_deg, {(a, b): t for a, b, t, _ in self.gaps})


@dataclass(frozen=True)
class _Intake:
    """The photos of one run: decoded (sorted by name), non-image files ignored, unreadable ones skipped
    ((name, why)), and whether they are SCENE/images itself."""

    photos: list[Photo]
    ignored: list[str]
    skipped: list[tuple[str, str]]
    in_place: bool


def run_poses(photos_dir, scene, opts: PosesOptions = PosesOptions()) -> PosesResult:
    """Photos (a folder, or a video: its sharpest frames, see ``video``) -> COLMAP model -> an LLFF /
    transforms.json / COLMAP dataset folder ``scene``.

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
    clip = None
    if is_video(photos_dir):
        clip = timed(times, "video", lambda: frames_from_video(photos_dir, scene, opts.video_frames, opts.force))
        photos_dir = clip.folder
    intake = timed(times, "read", lambda: _prepare(photos_dir, scene))
    try:
        return replace(_pose(photos_dir, scene, intake, opts, times), video=clip)
    except OSError as exc:  # radiance.files turns its own; this catches any other write
        raise os_error(exc, exc.filename or scene) from None


def _check_options(opts: PosesOptions) -> None:
    """InputError for a setting no stage can run with."""
    if opts.matcher not in matching.MATCHERS:
        raise InputError(f"unknown matcher {opts.matcher!r}; use auto, exhaustive or sequential")
    if opts.max_size < 100:
        raise InputError(f"--max-size {opts.max_size} is too small for SIFT; use 100 px or more (default 1024)")
    if opts.video_frames < MIN_PHOTOS:
        raise InputError(f"--video-frames {opts.video_frames} is too few; structure-from-motion needs at least "
                         f"{MIN_PHOTOS} (default 80)")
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
    key, matched, mapped = run_sfm(intake.photos, common, work, cache, opts, intake.in_place, times)
    models = mapped["models"]
    best = models[0] if models else {"names": [], "points": 0, "reproj": float("nan"), "dir": ""}
    _check_registered(photos_dir, names, best["names"], work / "log.txt")
    key = fingerprint(key, "undistort")
    cached(cache, times, "undistort", key, lambda: install_model(
        best["dir"], image_dir, scene, work, intake.in_place, opts.num_threads, len(best["names"])),
        (scene / "sparse" / "0" / "images.bin").exists(), invalidates=("write",))
    model = load_sparse_model(scene / "sparse" / "0")
    rows = llff_poses_bounds(model)
    key = fingerprint(key, "write")
    cached(cache, times, "write", key, lambda: write_outputs(scene, model, rows),
            all((scene / f).exists() for f in ("poses_bounds.npy", "transforms.json")))
    registered = set(model.names)
    # COLMAP may register a photo in more than one model: a separate model names only what the kept one lacks
    others = [tuple(n for n in m["names"] if n not in registered) for m in models[1:]]
    return PosesResult(scene, len(intake.photos) + len(intake.skipped), tuple(intake.ignored),
                       tuple(intake.skipped), tuple(model.names), tuple(n for n in names if n not in registered),
                       tuple(o for o in others if o), matched["matcher"], int(len(model.points)),
                       float(best["reproj"]), rows[:, 15:17].copy(), consecutive_rotation_jumps(model.cameras),
                       tuple(times), intake.in_place, float(matched.get("sequence_fraction", 0.0)),
                       tuple(mapped.get("dropped", ())), float(matched.get("neighbour_fraction", 0.0)),
                       gaps=tuple((a, b, t, k) for a, b, t, k in mapped.get("seams", ())),
                       loops=LoopCounts(*mapped["loops"]) if "loops" in mapped else None)


def _check_registered(photos_dir: Path, names: list[str], registered: list[str], log: Path) -> None:
    """Stop with one line when too few photos registered: under 60% of them, or under MIN_PHOTOS."""
    need = need_registered(len(names))
    if len(registered) >= need:
        return
    failed = [n for n in names if n not in set(registered)]
    shown = ", ".join(failed[:8]) + (f" and {len(failed) - 8} more" if len(failed) > 8 else "")
    raise InputError(f"only {len(registered)} of {len(names)} photos in {photos_dir} could be placed (need "
                     f"{need}); not placed: {shown}. Usual causes: blur, too little overlap between "
                     f"neighbouring photos, a plain or shiny background, moving objects (COLMAP log: {log})")
