"""The COLMAP stages of ``radiance poses`` in order, each reused when nothing it depends on changed:
features -> match -> map, then, when a walk's sequential pass left photos out, split the model or broke
the chain of neighbouring matches: bridge -> remap (``radiance.poses.bridge``), and only when that still
places too few: exhaustive -> exhaustive map, the last resort (minutes more for a few dozen photos).
A walk placed well enough then has its loops closed and its bridged gaps matched across under its poses:
loops -> loop map (``radiance.poses.loops``).

Bridging, loop closing and the last resort work on copies of the database (bridged.db, closed.db,
exhaustive.db), so the match stage's record keeps describing database.db. The result kept is the mapping that
places the most photos in its largest model; on a tie the later one, which was built on matches judged against
the earlier.
"""

from __future__ import annotations

import shutil
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from radiance.poses import bridge, loops, matching
from radiance.poses.cache import StageCache, fingerprint
from radiance.poses.model import image_poses
from radiance.poses.options import PosesOptions
from radiance.poses.photos import MIN_PHOTOS, Photo
from radiance.poses.progress import say
from radiance.poses.stage_runner import run_stage

MIN_REGISTERED_FRACTION = 0.6  # fewer registered than this (or fewer than MIN_PHOTOS): stop
INIT_MIN_TRI_ANGLE = 4.0  # degrees; LLFF's value (COLMAP's default 16 fails on hand-held walks)
UNRELIABLE_ERROR_RATIO = 3.0  # see colmap_stages.drop_unreliable


def need_registered(n: int) -> int:
    """How many of ``n`` photos must be placed for a run to go on."""
    return max(MIN_PHOTOS, int(np.ceil(MIN_REGISTERED_FRACTION * n)))


def placed(mapped: dict) -> int:
    """Photos in the largest model of a map stage's result."""
    return len(mapped["models"][0]["names"]) if mapped.get("models") else 0


def timed(times: list, stage: str, fn: Callable):
    """``fn()``, its wall time appended to ``times`` as (stage, seconds)."""
    t = time.perf_counter()
    out = fn()
    times.append((stage, time.perf_counter() - t))
    return out


def cached(cache: StageCache, times: list, stage: str, key: str, fn: Callable[[], dict | None],
           outputs_exist: bool = True, invalidates: tuple[str, ...] = ()) -> dict:
    """``stage``'s recorded result when ``key`` is unchanged and its outputs exist; else ``fn()``, timed,
    and recorded. Its record (and those of ``invalidates``) is dropped first: a failure leaves none."""
    done = cache.finished(stage, key)
    if done is not None and outputs_exist:
        return done
    cache.forget(stage, *invalidates)
    result = timed(times, stage, fn) or {}
    cache.mark(stage, key, result)
    return result


def remove(paths: list[Path]) -> None:
    """Delete files and folders of radiance's own working tree (SCENE/colmap), where they exist."""
    for p in paths:
        if p.is_dir():
            shutil.rmtree(p)
        else:
            p.unlink(missing_ok=True)


@contextmanager
def removed_on_failure(paths: list[Path]) -> Iterator[None]:
    """Delete ``paths`` when the block fails or is interrupted: a stage's half-written working files
    would only take space (a full disk) until the stage runs again."""
    try:
        yield
    except BaseException:
        remove(paths)
        raise


def run_sfm(photos: list[Photo], common: dict, work: Path, cache: StageCache, opts: PosesOptions, in_place: bool,
            times: list) -> tuple[str, dict, dict]:
    """Features, matching and mapping (bridged, or exhaustive as the last resort, where needed).

    Returns the fingerprint of the mapping kept, the match stage's result (its matcher the one that
    made the mapping kept) and the mapping's result (with "seams" when bridging ran)."""
    n = len(photos)
    # No distortion term in place (images/ must fit as they are) or per photo (undistorting each photo
    # with its own distortion would give each its own size, and a dataset has one).
    camera_model = "SIMPLE_PINHOLE" if in_place or not opts.single_camera else "SIMPLE_RADIAL"
    key = fingerprint([(p.name, p.size, p.orientation, p.path.stat().st_size, p.path.stat().st_mtime_ns)
                       for p in photos], camera_model, opts.single_camera, opts.max_size, opts.max_features)
    database = [work / f for f in ("database.db", "database.db-wal", "database.db-shm")]

    def features() -> dict:
        remove(database)
        with removed_on_failure(database):
            return run_stage("features", {**common, "max_size": opts.max_size, "max_features": opts.max_features,
                                          "camera_model": camera_model, "single_camera": opts.single_camera}, work, n)

    cached(cache, times, "features", key, features)
    key = fingerprint(key, opts.matcher, opts.overlap, opts.guided, matching.SEQUENCE_FRACTION,
                      matching.NEIGHBOUR_FRACTION)
    matched = cached(cache, times, "match", key, lambda: run_stage("match", {
        **common, "matcher": opts.matcher, "overlap": opts.overlap, "guided": opts.guided,
        "min_inliers": matching.MIN_INLIERS}, work, n))
    key = fingerprint(key, opts.seed, INIT_MIN_TRI_ANGLE, UNRELIABLE_ERROR_RATIO)
    mapped = cached(cache, times, "map", key, lambda: _map(common, work, n, opts, "database.db", "sparse"))
    if matched["matcher"] != "sequential":
        return key, matched, mapped
    if mapped.get("models") and (matched.get("breaks") or len(mapped["models"]) > 1 or placed(mapped) < n):
        key, mapped = _bridged(common, work, cache, opts, times, key, mapped)
    if placed(mapped) < need_registered(n):
        say(f"only {placed(mapped)} of {n} photos placed after bridging; matching every pair (exhaustive), "
            f"the last resort")
        return _exhaustive(common, work, cache, opts, times, key, matched, mapped)
    key, mapped = _closed(common, work, cache, opts, times, key, mapped)
    return key, matched, mapped


def _map(common: dict, work: Path, n: int, opts: PosesOptions, database: str, out: str) -> dict:
    """The map stage on SCENE/colmap/``database`` into SCENE/colmap/``out``."""
    remove([work / out])
    with removed_on_failure([work / out]):
        return run_stage("map", {**common, "database": str(work / database), "out": str(work / out),
                                 "init_min_tri_angle": INIT_MIN_TRI_ANGLE,
                                 "unreliable_error_ratio": UNRELIABLE_ERROR_RATIO, "seed": opts.seed}, work, n)


def _bridged(common: dict, work: Path, cache: StageCache, opts: PosesOptions, times: list, key: str,
             first: dict) -> tuple[str, dict]:
    """Bridge the first mapping's gaps and map again; (fingerprint, the mapping kept, with its seams)."""
    n = len(common["names"])
    key = fingerprint(key, "bridge", bridge.AGREE_DEG, bridge.MIN_BRIDGE_PAIRS, bridge.HOP)
    copies = [work / "bridged.db", work / "bridge_pairs.txt"]

    def bridging() -> dict:
        remove(copies)
        with removed_on_failure(copies):
            return run_stage("bridge", {**common, "models": [m["dir"] for m in first["models"]],
                                        "min_inliers": matching.MIN_INLIERS, "near": 2 * opts.overlap,
                                        "out_database": str(copies[0])}, work, n)

    found = cached(cache, times, "bridge", key, bridging, copies[0].is_file(), invalidates=("remap",))
    key = fingerprint(key, "remap")
    again = cached(cache, times, "remap", key, lambda: _map(common, work, n, opts, copies[0].name, "sparse_bridged"),
                   (work / "sparse_bridged").is_dir())
    kept = again if placed(again) >= placed(first) else first
    return key, {**kept, "seams": found["seams"]}


def _closed(common: dict, work: Path, cache: StageCache, opts: PosesOptions, times: list, key: str,
            mapped: dict) -> tuple[str, dict]:
    """Close the mapped walk's loops, match across its bridged gaps under its poses, and map again
    (``radiance.poses.loops``); (fingerprint, the mapping kept: the new one unless it places fewer photos,
    with "loops": loops.LoopCounts). A walk that never comes back to a view it saw and has no gap keeps its
    mapping as it is."""
    names = common["names"]
    index = {name: i for i, name in enumerate(names)}
    model = mapped["models"][0]["dir"]
    poses = {index[name]: pose for name, pose in image_poses(model).items() if name in index}
    pairs = loops.loop_pairs({i: r for i, (r, _) in poses.items()}, {i: c for i, (_, c) in poses.items()},
                             2 * opts.overlap)
    seams = [(index[a], index[b]) for a, b, turn, _ in mapped.get("seams", ()) if turn is not None]
    seam_pairs = sorted(set(loops.seam_pairs(seams, set(poses))) - set(pairs))
    if not pairs and not seam_pairs:
        return key, mapped
    key = fingerprint(key, "loops", loops.LOOP_VIEW_DEG, loops.LOOP_REACH, loops.LOOP_PER_PHOTO, loops.LOOP_AGREE_DEG,
                      loops.SEAM_REACH, loops.SEAM_EPIPOLAR_PX, loops.RATIO, loops.MAX_DESCRIPTOR_DIST)
    source = "bridged.db" if "seams" in mapped else "database.db"
    copies = [work / "closed.db", work / "loop_pairs.txt"]

    def closing() -> dict:
        remove(copies)
        with removed_on_failure(copies):
            return run_stage("loops", {**common, "database": str(work / source), "model": model, "pairs": pairs,
                                       "seam_pairs": seam_pairs, "min_inliers": matching.MIN_INLIERS,
                                       "out_database": str(copies[0])}, work, len(names))

    found = cached(cache, times, "loops", key, closing, copies[0].is_file(), invalidates=("loop map",))
    counts = [found["matched"], found["kept"], found["seam_matched"], found["seam_kept"]]
    if not found["kept"] and not found["seam_kept"]:
        return key, {**mapped, "loops": [*counts, False]}
    key = fingerprint(key, "loop map")
    again = cached(cache, times, "loop map", key,
                   lambda: _map(common, work, len(names), opts, copies[0].name, "sparse_closed"),
                   (work / "sparse_closed").is_dir())
    closed = placed(again) >= placed(mapped)
    bridged = {"seams": mapped["seams"]} if "seams" in mapped else {}  # the gaps stay as the bridge found them
    return key, {**(again if closed else mapped), **bridged, "loops": [*counts, closed]}


def _exhaustive(common: dict, work: Path, cache: StageCache, opts: PosesOptions, times: list, key: str,
                matched: dict, mapped: dict) -> tuple[str, dict, dict]:
    """Guided exhaustive matching and a mapping on a copy of the database; the better of the two mappings."""
    from radiance.poses.colmap_stages import copy_database

    n = len(common["names"])
    copy = work / "exhaustive.db"
    key = fingerprint(key, "exhaustive")

    def match_all() -> dict:
        remove([copy])
        with removed_on_failure([copy]):
            copy_database(str(work / "database.db"), str(copy))
            return run_stage("match", {**common, "database": str(copy), "matcher": "exhaustive",
                                       "overlap": opts.overlap, "guided": opts.guided,
                                       "min_inliers": matching.MIN_INLIERS}, work, n)

    everything = cached(cache, times, "exhaustive", key, match_all, copy.is_file(), invalidates=("exhaustive map",))
    key = fingerprint(key, "exhaustive map")
    again = cached(cache, times, "exhaustive map", key,
                   lambda: _map(common, work, n, opts, copy.name, "sparse_exhaustive"),
                   (work / "sparse_exhaustive").is_dir())
    if placed(again) > placed(mapped):
        return key, everything, again
    return key, matched, mapped
