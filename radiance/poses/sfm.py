"""Photos -> pycolmap -> a posed scene folder: the only module that runs COLMAP.

Reading the finished model and the pose math on it live in ``radiance.poses.model`` (pure Python +
numpy, never pycolmap, so loaders can import it).

``run_poses`` (``radiance poses PHOTOS --out SCENE``) runs structure-from-motion. Every pycolmap call runs
in a child process (``python -m radiance.poses.sfm STAGE ...``): glog's hundreds of lines go to
SCENE/colmap/log.txt, a crash cannot take the user's process down, and the Pillow-after-pycolmap heap
trap (TRAPS.md) never reaches the user's PNG writes. Stages: read (decode every photo; EXIF orientation
applied in a working copy, truncated files skipped by name), features (SIFT, one shared SIMPLE_RADIAL
camera by default, longest side ``max_size``), matching, mapping (incremental, init_min_tri_angle 4 as
LLFF), undistortion (PINHOLE), then images_{2,4,8}, poses_bounds.npy and transforms.json.

Matching and folds. A capture walked around a symmetric object (a round can on repetitive floor tiles)
has photos from opposite sides that look alike; any matcher that pairs far-apart photos (exhaustive, or
COLMAP's sequential default with ``quadratic_overlap``, which pairs i with i+2^k) lets those false pairs
fold the model (beer: a 169-175 degree jump between consecutive frames). Frames of a walk or video only
need their neighbours, so ``auto`` first matches each photo with its next ``overlap`` (10) photos by
name, no quadratic jumps; if at least 80% of consecutive photos then match each other, and for at
least half the photos the best match is the next or previous photo (``sequence_evidence``: photos that
all overlap, views inside a room, pass the first test in any order), the set is a sequence and that is
all, else (an unordered photo set) guided exhaustive matching is added (``PosesOptions.guided``). Loop
detection would need a vocabulary-tree file that is not available offline. A finished model whose consecutive
photos turn more than 60 degrees, in a set that behaves like a sequence, gets a warning.

Bad photos. Fewer than 5 photos, an empty or missing folder, or an unwritable output fail before any
work. Photos that do not register are named and left out of images/ and of every pose file. When fewer
than 60% of the readable photos (or fewer than 5) register, the run stops and names them: usual causes
are blur, too little overlap, a plain background, moving objects. Several models: the largest is kept,
the photos of the others are named. Under 20 registered photos is a warning (fields need more views).
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass
from pathlib import Path

import PIL.Image  # noqa: F401  (TRAPS: Pillow must be imported before pycolmap, or the next PNG write aborts)
import numpy as np

from radiance.poses.model import SparseModel, consecutive_rotation_jumps, llff_poses_bounds, load_sparse_model
from radiance.errors import InputError
from radiance.poses.photos import (MIN_PHOTOS, Photo, check_sizes, check_writable, list_photo_files, open_photo,
                             stage_working_copy)


MIN_REGISTERED_FRACTION = 0.6  # fewer registered than this (or fewer than MIN_PHOTOS): stop
FEW_PHOTOS_WARNING = 20  # fewer registered than this: a warning, NeRF-style fits need more views
FOLD_DEG = 60.0  # consecutive frames of a walk or a video never turn this much
INIT_MIN_TRI_ANGLE = 4.0  # degrees; LLFF's value (COLMAP's default 16 fails on hand-held walks)
UNRELIABLE_ERROR_RATIO = 3.0  # see _drop_unreliable
SEQUENCE_FRACTION = 0.8  # this share of consecutive photos matching each other ...
NEIGHBOUR_FRACTION = 0.5  # ... and this share best matching the next or previous one: a sequence
DOWNSCALES = (2, 4, 8)


# ---------------------------------------------------------------- SfM stages (run in a child process)
# Each runs inside `python -m radiance.poses.sfm STAGE ARGS.json`, so pycolmap's glog lines and any crash
# stay out of the user's process (and the Pillow/pycolmap heap trap never meets the user's PNG writes).

def _sfm_features(a: dict) -> dict:
    import pycolmap

    opts = pycolmap.FeatureExtractionOptions()
    opts.max_image_size = a["max_size"]
    opts.sift.max_num_features = a["max_features"]
    opts.num_threads = a["num_threads"]
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = a["camera_model"]
    mode = pycolmap.CameraMode.SINGLE if a["single_camera"] else pycolmap.CameraMode.PER_IMAGE
    pycolmap.extract_features(a["database"], a["image_dir"], image_names=a["names"], camera_mode=mode,
                              reader_options=reader, extraction_options=opts)
    return {}


def sequence_evidence(n: int, inliers: dict[tuple[int, int], int], min_inliers: int,
                      window: int) -> tuple[float, float]:
    """How much photos 0..n-1 (name order) behave like frames of a walk: (share of consecutive pairs with
    at least ``min_inliers`` verified inliers, share of photos whose best-matching photo within ``window``
    places is an immediate neighbour). ``inliers``: (i, j), i < j -> verified inliers; missing pairs count 0.

    The first alone mistakes an unordered set whose photos all overlap (views inside a room) for a walk;
    the second tells them apart: in a walk the next frame is the closest view (beer: 99% of photos), in
    an unordered set one of the ~2 x window candidates by chance (a rendered set: 10%).
    """
    if n < 2:
        return 0.0, 0.0
    consecutive = sum(inliers.get((i, i + 1), 0) >= min_inliers for i in range(n - 1)) / (n - 1)
    best_is_neighbour = 0
    for i in range(n):
        near = [j for j in range(max(0, i - window), min(n, i + window + 1)) if j != i]
        best = max(near, key=lambda j: inliers.get((min(i, j), max(i, j)), 0))
        best_is_neighbour += abs(best - i) == 1
    return consecutive, best_is_neighbour / n


def _sequence_evidence(database: str, names: list[str], min_inliers: int, window: int):
    """``sequence_evidence`` of the verified pairs in a COLMAP database (photos in ``names`` order)."""
    import pycolmap

    db = pycolmap.Database.open(database)
    try:
        index = {im.image_id: names.index(im.name) for im in db.read_all_images()}
        pair_ids, counts = db.read_two_view_geometry_num_inliers()
        inliers = {}
        for pid, k in zip(pair_ids, counts):
            i, j = sorted(index[a] for a in pycolmap.pair_id_to_image_pair(pid))
            inliers[(i, j)] = int(k)
    finally:
        db.close()
    return sequence_evidence(len(names), inliers, min_inliers, window)


def is_sequence(consecutive: float, neighbour: float) -> bool:
    """Whether photos with this ``sequence_evidence`` are frames of a walk or a video."""
    return consecutive >= SEQUENCE_FRACTION and neighbour >= NEIGHBOUR_FRACTION


def _clear_matches(database: str) -> None:
    """Forget every match and verified pair geometry in a COLMAP database (features stay)."""
    import pycolmap

    db = pycolmap.Database.open(database)
    try:
        db.clear_matches()
        db.clear_two_view_geometries()
    finally:
        db.close()


def _sfm_match(a: dict) -> dict:
    """Sequential matching inside a window of ``overlap`` neighbours (no quadratic jumps: see "Matching
    and folds" in the module docstring), then exhaustive matching when the photos are not a sequence."""
    import pycolmap

    _clear_matches(a["database"])  # a rerun with other settings matches every pair again
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = a["num_threads"]
    used = a["matcher"]
    if used in ("auto", "sequential"):
        pairing = pycolmap.SequentialPairingOptions()
        pairing.overlap = a["overlap"]
        pairing.quadratic_overlap = False
        pycolmap.match_sequential(a["database"], matching_options=matching, pairing_options=pairing)
        if used == "auto":
            consecutive, neighbour = _sequence_evidence(a["database"], a["names"], a["min_inliers"], a["overlap"])
            used = "sequential" if is_sequence(consecutive, neighbour) else "exhaustive"
            print(f"RADIANCE consecutive photos matched: {consecutive:.0%}, best match the next or previous "
                  f"photo: {neighbour:.0%} -> {used}", file=sys.stderr, flush=True)
    if used == "exhaustive":  # unguided, the pairs already matched above are skipped by COLMAP
        if a["guided"]:  # guided: every pair again, each under its verified geometry (PosesOptions.guided)
            _clear_matches(a["database"])
            matching.guided_matching = True
        pycolmap.match_exhaustive(a["database"], matching_options=matching)
    consecutive, neighbour = _sequence_evidence(a["database"], a["names"], a["min_inliers"], a["overlap"])
    return {"matcher": used, "sequence_fraction": consecutive, "neighbour_fraction": neighbour}


def _sfm_map(a: dict) -> dict:
    import pycolmap

    opts = pycolmap.IncrementalPipelineOptions()
    opts.mapper.init_min_tri_angle = a["init_min_tri_angle"]
    opts.multiple_models = True
    opts.min_model_size = 3  # report small separate models by name instead of silently dropping them
    opts.num_threads = a["num_threads"]
    opts.random_seed = a["seed"]
    opts.extract_colors = False
    out = Path(a["out"])
    out.mkdir(parents=True, exist_ok=True)
    recs = pycolmap.incremental_mapping(a["database"], a["image_dir"], str(out), options=opts)
    dropped = []
    if recs:
        k, rec = max(recs.items(), key=lambda kv: kv[1].num_reg_images())
        dropped = _drop_unreliable(rec)
        if dropped:
            rec.write_binary(str(out / str(k)))
    models = []
    for k, rec in sorted(recs.items()):
        names = sorted(im.name for im in rec.images.values() if im.has_pose)
        models.append({"dir": str(out / str(k)), "names": names, "points": rec.num_points3D(),
                       "reproj": float(rec.compute_mean_reprojection_error())})
    return {"models": sorted(models, key=lambda m: -len(m["names"])), "dropped": dropped}


def _drop_unreliable(rec) -> list[str]:
    """Deregister images the mapper placed on little, badly fitting evidence; returns their names.

    Measured: a misplaced view (50-58 degrees off the truth, in a rendered orbit at 640 px) kept 0.13x
    the median image's observations at 5.5x the median image's reprojection error; correctly placed
    views of the beer walk and the renders stay within 1.7x the error (some at 0.2x the observations).
    So: dropped when the median error is over UNRELIABLE_ERROR_RATIO x the typical one AND it keeps
    under half the typical observations.
    """
    stats = {}
    for im in rec.images.values():
        if im.has_pose:
            errs = [rec.points3D[p.point3D_id].error for p in im.points2D if p.has_point3D()]
            stats[im.image_id] = (len(errs), float(np.median(errs)) if errs else np.inf)
    if len(stats) < 3:
        return []
    obs_med = np.median([n for n, _ in stats.values()])
    err_med = np.median([e for _, e in stats.values()])
    bad = [i for i, (n, e) in stats.items() if e > UNRELIABLE_ERROR_RATIO * err_med and n < 0.5 * obs_med]
    names = []
    for i in bad:
        names.append(rec.images[i].name)
        rec.deregister_frame(rec.images[i].frame_id)
    return sorted(names)


def _sfm_undistort(a: dict) -> dict:
    import pycolmap

    pycolmap.undistort_images(a["out"], a["model"], a["image_dir"], num_threads=a["num_threads"])
    return {}


SFM_STAGES = {"features": _sfm_features, "match": _sfm_match, "map": _sfm_map, "undistort": _sfm_undistort}


def _child_main(argv: list[str]) -> int:
    """Entry of the SfM child: ``python -m radiance.poses.sfm STAGE ARGS.json RESULT.json``."""
    import json

    stage, args_path, result_path = argv
    result = SFM_STAGES[stage](json.loads(Path(args_path).read_text()))
    Path(result_path).write_text(json.dumps(result))
    return 0


# ---------------------------------------------------------------- running the pipeline (user's process)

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
        return is_sequence(self.sequence_fraction, self.neighbour_fraction)

    def folds(self) -> list[tuple[str, str, float]]:
        """(photo, next photo, degrees) for every consecutive turn above FOLD_DEG."""
        return [(self.names[i], self.names[i + 1], float(d)) for i, d in enumerate(self.jumps_deg)
                if d > FOLD_DEG]


PROGRESS = {  # glog line -> (done, total) for each stage's progress bar
    "features": re.compile(r"Processed file \[(\d+)/(\d+)\]"),
    "match": re.compile(r"Processing (?:image|block) \[(\d+)/(\d+)"),
    "map": re.compile(r"Registering image #\d+ \(num_reg_frames=(\d+)\)"),
    "undistort": re.compile(r"Undistorting image \[(\d+)/(\d+)\]"),
}
LABELS = {"features": "features", "match": "matching", "map": "mapping", "undistort": "undistortion"}


class _bar:
    """A tqdm bar on a terminal; elsewhere (a log file, CI) one plain line per stage when it ends."""

    def __init__(self, total: int, label: str):
        import time

        from tqdm import tqdm

        self.label, self.t0, self.plain = label, time.perf_counter(), not sys.stderr.isatty()
        self.bar = tqdm(total=total, desc=f"{label:12s}", unit="img", dynamic_ncols=True, disable=self.plain)

    def __enter__(self):
        return self.bar

    def __exit__(self, *exc):
        import time

        if self.plain and exc[0] is None:
            _say(f"{self.label}: {self.bar.n}/{self.bar.total} images, {time.perf_counter() - self.t0:.1f} s")
        self.bar.close()
        return False


def _run_child(stage: str, args: dict, work: Path, total: int) -> dict:
    """Run one SfM stage in a child process; glog goes to work/log.txt, a progress bar to the terminal."""
    import json
    import subprocess

    args_path, result_path = work / f"{stage}.args.json", work / f"{stage}.result.json"
    args_path.write_text(json.dumps(args))
    result_path.unlink(missing_ok=True)
    log_path = work / "log.txt"
    cmd = [sys.executable, "-m", "radiance.poses.sfm", stage, str(args_path), str(result_path)]
    tail: list[str] = []
    with open(log_path, "a") as log, _bar(total, LABELS[stage]) as bar:
        log.write(f"==== {stage}\n")
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        for line in proc.stdout:
            log.write(line)
            tail = (tail + [line.rstrip()])[-5:]
            m = PROGRESS[stage].search(line)
            if m:
                if stage == "map":  # the mapper may restart (several models): show the most registered
                    bar.n = max(bar.n, min(int(m.group(1)), total))
                else:
                    bar.total = int(m.group(2)) if stage != "match" else bar.total
                    bar.n = int(m.group(1)) if stage != "match" else min(int(m.group(1)), bar.total)
                bar.refresh()
            elif line.startswith("RADIANCE "):
                bar.write(line[len("RADIANCE "):].rstrip(), file=sys.stderr)
        rc = proc.wait()
        if rc != 0 or not result_path.exists():
            last = re.sub(r"^[IWEF]\d+ [\d:.]+ +\d+ \S+\] ", "", tail[-1]) if tail else ""
            raise InputError(f"COLMAP's {LABELS[stage]} stage failed (exit code {rc}: {last[:160]}); "
                             f"full log in {log_path}")
        result = json.loads(result_path.read_text())
        bar.n = len(result["models"][0]["names"]) if stage == "map" and result["models"] else \
            bar.n if stage == "map" else bar.total
        bar.refresh()
    return result


class _Stages:
    """Stage bookkeeping in work/stages.json: a stage is reused when its fingerprint is unchanged."""

    def __init__(self, work: Path):
        import json

        self.path = work / "stages.json"
        self.done = json.loads(self.path.read_text()) if self.path.exists() else {}

    def key(self, *parts) -> str:
        import hashlib
        import json

        return hashlib.sha1(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()

    def finished(self, stage: str, key: str) -> dict | None:
        entry = self.done.get(stage)
        return entry["result"] if entry and entry["key"] == key else None

    def mark(self, stage: str, key: str, result: dict) -> None:
        import json

        self.done[stage] = {"key": key, "result": result}
        self.path.write_text(json.dumps(self.done, indent=1))


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _prepare(photos_dir: Path, scene: Path, opts: PosesOptions):
    """Checks that need no work (folder, count, output writable), then decodes every photo."""
    files, ignored = list_photo_files(photos_dir)
    check_writable(scene)
    in_place = photos_dir.resolve() == (scene / "images").resolve()
    ours = (scene / "colmap" / "stages.json").is_file()
    if not in_place and not ours and (scene / "images").exists():
        raise InputError(f"{scene / 'images'} already exists and radiance poses did not write it; pick another "
                         f"--out, or pass {scene / 'images'} as PHOTOS to pose those photos in place")
    photos, skipped = [], []
    with _bar(len(files), "reading") as bar:
        for i, f in enumerate(files):
            try:
                photos.append(open_photo(f))
            except (OSError, SyntaxError, ValueError) as exc:  # PIL: truncated/corrupt files
                skipped.append((f.name, str(exc).split("\n")[0] or type(exc).__name__))
            bar.n = i + 1  # set, not update(): a disabled bar still counts for the plain line
            bar.refresh()
    for name, why in skipped:
        _say(f"skipping {photos_dir / name}: unreadable ({why})")
    if len(photos) < MIN_PHOTOS:
        raise InputError(f"{photos_dir} has only {len(photos)} readable photos; structure-from-motion needs "
                         f"at least {MIN_PHOTOS}")
    check_sizes(photos)
    if in_place and any(p.orientation != 1 for p in photos):
        odd = next(p.name for p in photos if p.orientation != 1)
        raise InputError(f"{photos_dir / odd} is EXIF-rotated, so images/ cannot be used in place; "
                         f"run `radiance poses PHOTOS --out SCENE` on a separate photos folder")
    return photos, ignored, skipped, in_place


def _clear_outputs(scene: Path, in_place: bool) -> None:
    import shutil

    for sub in ["colmap", "sparse"] + [f"images_{f}" for f in DOWNSCALES] + ([] if in_place else ["images"]):
        if (scene / sub).is_dir():
            shutil.rmtree(scene / sub)
    for f in ("poses_bounds.npy", "transforms.json"):
        (scene / f).unlink(missing_ok=True)


def _timed(times: list, stage: str, fn):
    import time

    t = time.perf_counter()
    out = fn()
    times.append((stage, time.perf_counter() - t))
    return out


def run_poses(photos_dir, scene, opts: PosesOptions = PosesOptions()) -> PosesResult:
    """Photos -> COLMAP model -> an LLFF / transforms.json / COLMAP dataset folder ``scene``.

    Writes scene/sparse/0/*.bin (PINHOLE), scene/images/ (undistorted, registered photos only),
    scene/images_{2,4,8}/ (PNG), scene/poses_bounds.npy (LLFF, rows by name) and scene/transforms.json;
    COLMAP's database, log and intermediate models live in scene/colmap/. Finished stages are reused
    when nothing they depend on changed; ``opts.force`` starts over. Raises InputError on bad input
    (before any work where it can be told up front) and when too few photos register.
    """
    photos_dir, scene = Path(photos_dir), Path(scene)
    if opts.matcher not in ("auto", "exhaustive", "sequential"):
        raise InputError(f"unknown matcher {opts.matcher!r}; use auto, exhaustive or sequential")
    if opts.max_size < 100:
        raise InputError(f"--max-size {opts.max_size} is too small for SIFT; use 100 px or more (default 1024)")
    times: list[tuple[str, float]] = []
    photos, ignored, skipped, in_place = _timed(times, "read", lambda: _prepare(photos_dir, scene, opts))
    if opts.force:
        _clear_outputs(scene, in_place)
    work = scene / "colmap"
    (work / "input").mkdir(parents=True, exist_ok=True)
    stages = _Stages(work)
    image_dir = photos_dir if in_place else work / "input"
    if not in_place:
        for p in photos:
            stage_working_copy(p, image_dir / p.name)
    names = [p.name for p in photos]
    common = {"database": str(work / "database.db"), "image_dir": str(image_dir), "names": names,
              "num_threads": opts.num_threads}
    key, matched, mapped = _sfm(photos, common, work, stages, opts, in_place, times)
    models = mapped["models"]
    best = models[0] if models else {"names": [], "points": 0, "reproj": float("nan"), "dir": ""}
    _check_registered(photos_dir, names, best["names"], work / "log.txt")
    key = stages.key(key, "undistort")
    if stages.finished("undistort", key) is None or not (scene / "sparse" / "0" / "images.bin").exists():
        _timed(times, "undistort", lambda: _undistort(best["dir"], image_dir, scene, work, in_place,
                                                     opts.num_threads, len(best["names"])))
        stages.mark("undistort", key, {})
        stages.done.pop("write", None)
    model = load_sparse_model(scene / "sparse" / "0")
    rows = llff_poses_bounds(model)
    key = stages.key(key, "write")
    if stages.finished("write", key) is None or not (scene / "poses_bounds.npy").exists():
        _timed(times, "write", lambda: _write_outputs(scene, model, rows))
        stages.mark("write", key, {})
    registered = set(model.names)
    # COLMAP may register a photo in more than one model: a separate model names only what the kept one lacks
    others = [tuple(n for n in m["names"] if n not in registered) for m in models[1:]]
    return PosesResult(scene, len(photos) + len(skipped), tuple(ignored), tuple(skipped), tuple(model.names),
                       tuple(n for n in names if n not in registered), tuple(o for o in others if o),
                       matched["matcher"], int(len(model.points)), float(best["reproj"]), rows[:, 15:17].copy(),
                       consecutive_rotation_jumps(model.cameras), tuple(times), in_place,
                       float(matched.get("sequence_fraction", 0.0)), tuple(mapped.get("dropped", ())),
                       float(matched.get("neighbour_fraction", 0.0)))


def _sfm(photos: list[Photo], common: dict, work: Path, stages: _Stages, opts: PosesOptions, in_place: bool,
         times: list) -> tuple[str, dict, dict]:
    """Features, matching and mapping, each reused when its fingerprint (inputs + settings) is unchanged.

    Returns the mapping stage's fingerprint and the match and map stages' results."""
    import shutil

    n = len(photos)
    # No distortion term in place (images/ must fit as they are) or per photo (undistorting each photo
    # with its own distortion would give each its own size, and a dataset has one).
    camera_model = "SIMPLE_PINHOLE" if in_place or not opts.single_camera else "SIMPLE_RADIAL"
    key = stages.key([(p.name, p.size, p.orientation, p.path.stat().st_size, p.path.stat().st_mtime_ns)
                      for p in photos], camera_model, opts.single_camera, opts.max_size, opts.max_features)
    if stages.finished("features", key) is None:
        for f in ("database.db", "database.db-wal", "database.db-shm"):
            (work / f).unlink(missing_ok=True)
        res = _timed(times, "features", lambda: _run_child("features", {
            **common, "max_size": opts.max_size, "max_features": opts.max_features,
            "camera_model": camera_model, "single_camera": opts.single_camera}, work, n))
        stages.mark("features", key, res)
    key = stages.key(key, opts.matcher, opts.overlap, opts.guided, SEQUENCE_FRACTION, NEIGHBOUR_FRACTION)
    matched = stages.finished("match", key)
    if matched is None:
        matched = _timed(times, "match", lambda: _run_child("match", {
            **common, "matcher": opts.matcher, "overlap": opts.overlap, "guided": opts.guided, "min_inliers": 15},
            work, n))
        stages.mark("match", key, matched)
    key = stages.key(key, opts.seed, INIT_MIN_TRI_ANGLE, UNRELIABLE_ERROR_RATIO)
    mapped = stages.finished("map", key)
    if mapped is None:
        shutil.rmtree(work / "sparse", ignore_errors=True)
        mapped = _timed(times, "map", lambda: _run_child("map", {
            **common, "out": str(work / "sparse"), "init_min_tri_angle": INIT_MIN_TRI_ANGLE,
            "seed": opts.seed}, work, n))
        stages.mark("map", key, mapped)
    return key, matched, mapped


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


def _undistort(model_dir: str, image_dir: Path, scene: Path, work: Path, in_place: bool,
               num_threads: int, n: int) -> None:
    """Undistort the chosen model to PINHOLE into scene/images and scene/sparse/0 (registered only)."""
    import shutil

    sparse0 = scene / "sparse" / "0"
    shutil.rmtree(scene / "sparse", ignore_errors=True)
    sparse0.mkdir(parents=True)
    if in_place:  # SIMPLE_PINHOLE model of the photos as they are: nothing to undistort
        for f in ("cameras.bin", "images.bin", "points3D.bin"):
            shutil.copyfile(Path(model_dir) / f, sparse0 / f)
        return
    out = work / "undistorted"
    shutil.rmtree(out, ignore_errors=True)
    _run_child("undistort", {"out": str(out), "model": model_dir, "image_dir": str(image_dir),
                             "num_threads": num_threads}, work, n)
    for f in (out / "sparse").iterdir():
        shutil.move(str(f), sparse0 / f.name)
    shutil.rmtree(scene / "images", ignore_errors=True)
    shutil.move(str(out / "images"), scene / "images")
    shutil.rmtree(out)


def _write_outputs(scene: Path, model: SparseModel, rows: np.ndarray) -> None:
    """images_{2,4,8} (PNG), poses_bounds.npy (``rows``, (N, 17)) and transforms.json of ``model``."""
    import json
    import shutil

    for f in DOWNSCALES:
        shutil.rmtree(scene / f"images_{f}", ignore_errors=True)
        (scene / f"images_{f}").mkdir()
    for name in model.names:  # PNG like LLFF's `mogrify -format png`; level 3 encodes fastest here
        with PIL.Image.open(scene / "images" / name) as im:
            im = im.convert("RGB")
            for f in DOWNSCALES:
                im.resize((im.width // f, im.height // f), PIL.Image.LANCZOS).save(
                    scene / f"images_{f}" / (Path(name).stem + ".png"), compress_level=3)
    np.save(scene / "poses_bounds.npy", rows, allow_pickle=False)
    from radiance.camera import to_transforms

    meta = to_transforms(model.cameras, [f"images/{n}" for n in model.names])
    (scene / "transforms.json").write_text(json.dumps(meta, indent=1))


def format_summary(r: PosesResult) -> str:
    """The multi-line summary ``radiance poses`` prints."""
    lines = [f"photos found:   {r.found}" + (f" (+{len(r.ignored)} non-image files ignored)" if r.ignored else ""),
             f"registered:     {len(r.names)} of {r.found - len(r.skipped)} readable ({r.matcher} matching)",
             f"3D points:      {r.n_points}, mean reprojection error {r.reproj_px:.2f} px",
             f"bounds:         near {r.bounds[:, 0].min():.3g} .. far {r.bounds[:, 1].max():.3g} (world units)",
             f"largest turn between consecutive photos: {r.jumps_deg.max() if len(r.jumps_deg) else 0:.1f} deg"]
    if r.skipped:
        lines.append("unreadable, skipped: " + ", ".join(n for n, _ in r.skipped))
    in_others = {n for names in r.other_models for n in names} | set(r.dropped)
    if r.dropped:
        lines.append("placed unreliably (few, badly fitting points), left out: " + ", ".join(r.dropped))
    lost = [n for n in r.unregistered if n not in in_others]
    if lost:
        lines.append("not placed (left out of images/ and poses): " + ", ".join(lost))
    if r.unregistered and r.in_place:
        lines.append("note: images/ is the input folder and keeps the photos not placed; images_2/4/8, "
                     "poses_bounds.npy and transforms.json leave them out")
    for k, others in enumerate(r.other_models):
        lines.append(f"separate model {k + 1} (left out: only the largest model is kept): " + ", ".join(others))
    for a, b, d in (r.folds() if r.is_sequence else []):  # unordered sets may turn anywhere
        lines.append(f"warning: {a} -> {b} turns {d:.0f} deg, but consecutive frames overlap: the model is "
                     f"probably folded (a symmetric scene)" + ("" if r.matcher == "sequential" else
                                                               "; try --matcher sequential"))
    if len(r.names) < FEW_PHOTOS_WARNING:
        lines.append(f"warning: only {len(r.names)} photos placed; radiance fields usually need 20 or more")
    lines.append("stage times:    " + ", ".join(f"{s} {t:.1f} s" for s, t in r.stage_seconds))
    lines.append(f"dataset written to {r.scene}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))
