"""``radiance synth``: render a ground-truth dataset of a built-in Mitsuba scene (scenes/).

Output folder layout (dataset.py reads exactly this):

- ``images/{train,test}_NNN.png``: sRGB 8-bit RGB; ``images/<name>.exr``: the same render, linear RGB float;
- ``depth/<name>.exr``: one channel ``Y``, float32 camera z-depth (along the camera's +z, world units) of
  the surface seen through each pixel centre, 0 where the ray hits nothing (the background);
- ``poses_bounds.npy``: (N, 17) LLFF rows of all views in sorted file-name order (test_* before train_*),
  near/far the 0.1 / 99.9 percentiles of each view's depth, as LLFF's imgs2poses does;
- ``transforms.json`` (all views, same order), ``transforms_train.json``, ``transforms_test.json``;
- ``manifest.json``: scene, description, rig, seed, width, height, spp, integrator (Mitsuba dict), sampler,
  bbox [[minx, miny, minz], [maxx, maxy, maxz]] (world: the object region; a room lies outside it),
  background [r, g, b] (sRGB in [0, 1]; null when a room fills the background), train and
  test (PNG file names, e.g. "train_000.png"), radiance_version. An existing OUT is replaced only when it
  is empty or holds an earlier synth dataset and nothing else: the files its manifest's views name
  (``dataset_files``); any other file (a run, notes) makes synth refuse, deleting nothing.

The same arguments give byte-identical files: the rig's numpy RNG and each view's Mitsuba sampler seed
derive from ``seed``; only the colour EXRs may differ, by 1 ulp in a few pixels, as Dr.Jit's two threads
sum a pixel's samples in the order they are scheduled (under load 7 of 150 renders of the same views; none
of 150 on one thread, which costs 58% more time at 256 spp, so synth keeps both). Everything is written to
a temporary sibling folder renamed into place at the end.
"""

from __future__ import annotations

import itertools
import json
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np

from radiance import __version__, camera
from radiance.camera import Camera
from radiance.errors import InputError
from radiance.images import linear_to_srgb, write_exr, write_png

RIGS = ("orbit", "hemisphere", "forward", "arc")
ORBIT_TRAIN_ELEVATIONS_DEG = (15.0, 45.0)  # train views alternate between two rings...
ORBIT_TEST_ELEVATION_DEG = 30.0  # ...and test views lie on a ring between them: never a training position
HEMISPHERE_ELEVATION_DEG = (10.0, 85.0)  # above the slab's plane; below 90 so look_at's up stays defined
FORWARD_DIRECTION = (0.0, -math.cos(math.radians(25.0)), math.sin(math.radians(25.0)))  # target -> plane
FORWARD_EXTENT = (0.35, 0.25)  # half-size of the camera plane (right, up) per 4 world units of distance
ARC_SPAN_DEG = 90.0  # an arc in front of a wall: azimuths -135..-45 (cameras on the -y side, facing +y)
ARC_TRAIN_ELEVATIONS_DEG = (15.0, 40.0)  # train views alternate between two heights along the arc...
ARC_TEST_ELEVATION_DEG = 27.5  # ...test views lie between them, half an azimuth step from any train view
SAMPLER = "ldsampler"  # low-discrepancy: 4x fewer samples than independent for the same seed-to-seed PSNR
SPLITS = ("train", "test")


def list_scenes() -> list[tuple[str, str]]:
    """(name, one-line description) of every built-in scene."""
    from scenes import SCENES

    return [(name, spec.description) for name, spec in SCENES.items()]


# ---------------------------------------------------------------- rigs (pure)

def rig_poses(rig: str, n: int, distance: float, target, split: str, seed: int) -> list[np.ndarray]:
    """``n`` world_from_cam (4, 4) float64 poses (OpenCV axes) of one split of a camera rig.

    orbit: train on two rings (15 and 45 degrees elevation), test on a ring at 30 degrees, azimuths
    offset by a seeded random angle; hemisphere: directions uniform in solid angle between 10 and 85
    degrees elevation (as NeRF-synthetic), test drawn like train from another stream; forward:
    LLFF-like, cameras uniform on a small plane facing the target from -y, all with one orientation; arc:
    a hand-held arc in front of a wall, ARC_SPAN_DEG of azimuth on the -y side, train views evenly along it
    at two alternating heights, test views between them at a middle height (no seed: a fixed walk).
    distance: world units from ``target`` (x, y, z) to the cameras (to the plane's centre for forward).
    """
    target = np.asarray(target, dtype=np.float64)
    rng = np.random.default_rng([seed, SPLITS.index(split)])
    if rig == "orbit":
        if split == "test":
            return camera.orbit_poses(target, distance, ORBIT_TEST_ELEVATION_DEG, n, start_deg=rng.uniform(0, 360))
        step = 360.0 / max(1, (n + 1) // 2)  # the upper ring is turned half a step against the lower
        rings = [camera.orbit_poses(target, distance, el, (n + 1 - k) // 2, start_deg=0.5 * step * k)
                 for k, el in enumerate(ORBIT_TRAIN_ELEVATIONS_DEG)]
        return [rings[i % 2][i // 2] for i in range(n)]
    if rig == "hemisphere":
        lo, hi = (math.sin(math.radians(e)) for e in HEMISPHERE_ELEVATION_DEG)
        z, az = rng.uniform(lo, hi, n), rng.uniform(0, 2 * math.pi, n)
        dirs = np.stack([np.sqrt(1 - z**2) * np.cos(az), np.sqrt(1 - z**2) * np.sin(az), z], axis=1)
        return [camera.look_at(target + distance * d, target) for d in dirs]
    if rig == "forward":
        centre = camera.look_at(target + distance * np.asarray(FORWARD_DIRECTION), target)
        offsets = rng.uniform(-1, 1, (n, 2)) * np.asarray(FORWARD_EXTENT) * distance / 4.0
        poses = []
        for dx, dy in offsets:
            m = centre.copy()
            m[:3, 3] += dx * m[:3, 0] - dy * m[:3, 1]  # OpenCV +y is down: -dy moves the camera up
            poses.append(m)
        return poses
    if rig == "arc":
        offset = 0.5 if split == "test" else 0.0
        poses = []
        for k in range(n):
            az = math.radians(-90.0 - 0.5 * ARC_SPAN_DEG + ARC_SPAN_DEG * (k + 0.25 + offset) / n)
            el = math.radians(ARC_TEST_ELEVATION_DEG if split == "test" else ARC_TRAIN_ELEVATIONS_DEG[k % 2])
            d = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
            poses.append(camera.look_at(target + distance * d, target))
        return poses
    raise InputError(f"unknown rig {rig!r}; use one of: {', '.join(RIGS)}")


def view_seed(seed: int, split: str, index: int) -> int:
    """Mitsuba sampler seed (uint32) of one view, distinct per (seed, split, index)."""
    return int(np.random.SeedSequence([seed, SPLITS.index(split), index]).generate_state(1)[0])


def near_far(depth: np.ndarray, cam: Camera, bbox) -> tuple[float, float]:
    """LLFF bounds of one view (world units): 0.1 and 99.9 percentiles of its (H, W) z-depths > 0.

    A view that sees no geometry falls back to the z-range of the bbox's corners ((2, 3) min, max).
    """
    z = depth[depth > 0]
    if z.size:
        return float(np.percentile(z, 0.1)), float(np.percentile(z, 99.9))
    corners = np.array(list(itertools.product(*zip(*bbox))), dtype=np.float64)  # (8, 3)
    _, _, cz = camera.project(cam, corners)
    return max(float(cz.min()), 1e-3), max(float(cz.max()), 2e-3)


def srgb8(linear: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 sRGB-encoded image of a (H, W, 3) linear RGB image (clipped to [0, 1])."""
    return np.round(linear_to_srgb(linear) * 255.0).astype(np.uint8)


# ---------------------------------------------------------------- Mitsuba rendering

def load_scene(spec, cam: Camera, spp: int):
    """Mitsuba scene of ``spec`` with one sensor ("camera") of ``cam``'s intrinsics and pose.

    The box filter keeps each sample in its own pixel, like the pixel-footprint average a radiance
    field renders; ``spp`` samples per pixel from the low-discrepancy sampler.
    """
    import mitsuba as mi

    p = camera.mitsuba_perspective(cam)
    scene = spec.build()
    scene["integrator"] = dict(spec.integrator)
    scene["camera"] = {
        "type": "perspective", "fov": p["fov_x_deg"], "fov_axis": "x",
        "principal_point_offset_x": p["principal_point_offset_x"],
        "principal_point_offset_y": p["principal_point_offset_y"],
        "to_world": mi.ScalarTransform4f(camera.mitsuba_to_world(cam)),
        "film": {"type": "hdrfilm", "width": p["width"], "height": p["height"], "rfilter": {"type": "box"},
                 "pixel_format": "rgb"},
        "sampler": {"type": SAMPLER, "sample_count": spp},
    }
    return mi.load_dict(scene)


def render_view(scene, params, cam: Camera, seed: int) -> np.ndarray:
    """(H, W, 3) float32 linear RGB render of ``scene`` from ``cam`` (same intrinsics as the sensor)."""
    import mitsuba as mi

    params["camera.to_world"] = mi.ScalarTransform4f(camera.mitsuba_to_world(cam))
    params.update()
    return np.asarray(mi.render(scene, seed=seed).numpy(), dtype=np.float32)


def depth_map(scene, cam: Camera) -> np.ndarray:
    """(H, W) float32 camera z-depth (world units) of the first hit through each pixel centre; 0 on a miss."""
    import mitsuba as mi

    v, u = np.mgrid[0:cam.height, 0:cam.width] + 0.5
    origins, dirs = camera.pixel_rays(cam, u, v)
    o, d = origins.reshape(-1, 3).T.astype(np.float32), dirs.reshape(-1, 3).T.astype(np.float32)
    si = scene.ray_intersect(mi.Ray3f(mi.Point3f(*o), mi.Vector3f(*d)))
    t = np.where(si.is_valid().numpy(), si.t.numpy(), 0.0)
    z = t * (dirs.reshape(-1, 3) @ cam.world_from_cam[:3, 2])
    return z.reshape(cam.height, cam.width).astype(np.float32)


# ---------------------------------------------------------------- files

METADATA_FILES = ("poses_bounds.npy", "transforms.json", "transforms_train.json", "transforms_test.json",
                  "manifest.json")
FOLDERS = ("images", "depth")


def view_files(name: str) -> tuple[str, str, str]:
    """The files of one view, relative to the dataset folder: PNG, linear EXR, depth EXR."""
    return f"images/{name}.png", f"images/{name}.exr", f"depth/{name}.exr"


def dataset_files(manifest: dict) -> set[str]:
    """Every file (relative, '/'-separated) a synth dataset with this manifest.json holds."""
    names = [Path(n).stem for n in [*manifest.get("train", []), *manifest.get("test", [])]]
    return {f for n in names for f in view_files(n)} | set(METADATA_FILES)


def write_view(root: Path, name: str, image: np.ndarray, depth: np.ndarray) -> None:
    """PNG (sRGB 8-bit), linear EXR and depth EXR of one view, under ``root``."""
    png, exr, depth_exr = view_files(name)
    write_png(root / png, srgb8(image))
    write_exr(root / exr, image)
    write_exr(root / depth_exr, depth)


def write_json(path: Path, content: dict) -> None:
    """Write ``content`` as indented JSON (stable key order, so reruns give identical bytes)."""
    path.write_text(json.dumps(content, indent=2) + "\n")


def write_metadata(root: Path, spec, views: dict[str, Camera], bounds: dict[str, tuple[float, float]],
                   settings: dict) -> None:
    """poses_bounds.npy, transforms*.json and manifest.json for ``views`` (name -> Camera)."""
    names = sorted(views)
    rows = [camera.to_llff_row(views[n], *bounds[n]) for n in names]
    np.save(root / "poses_bounds.npy", np.asarray(rows, dtype=np.float64), allow_pickle=False)
    write_json(root / "transforms.json", camera.to_transforms([views[n] for n in names],
                                                              [f"images/{n}.png" for n in names]))
    split = {s: [n for n in names if n.startswith(s + "_")] for s in SPLITS}
    for s, members in split.items():
        write_json(root / f"transforms_{s}.json", camera.to_transforms([views[n] for n in members],
                                                                       [f"images/{n}.png" for n in members]))
    write_json(root / "manifest.json", {
        "scene": spec.name, "description": spec.description, **settings,
        "integrator": spec.integrator, "sampler": SAMPLER,
        "bbox": [list(spec.bbox[0]), list(spec.bbox[1])],
        "background": None if spec.background is None else list(spec.background),
        "train": [f"{n}.png" for n in split["train"]], "test": [f"{n}.png" for n in split["test"]],
        "radiance_version": __version__})


# ---------------------------------------------------------------- the stage

def make_views(spec, rig: str, n_train: int, n_test: int, res: int, seed: int) -> dict[str, tuple[Camera, int]]:
    """name -> (Camera, sampler seed) of every view; square images, the scene's field of view."""
    f = 0.5 * res / math.tan(math.radians(spec.fov_x_deg) / 2)
    views = {}
    for split, n in (("train", n_train), ("test", n_test)):
        width = max(3, len(str(n - 1)))  # zero-padded so file-name order is view order
        for i, pose in enumerate(rig_poses(rig, n, spec.camera_distance, spec.target, split, seed)):
            cam = Camera(pose, f, f, res / 2, res / 2, res, res)
            views[f"{split}_{i:0{width}d}"] = (cam, view_seed(seed, split, i))
    return views


def check_args(scene: str, views: int, test_views: int, res: int, spp: int | None, rig: str):
    """The SceneSpec of ``scene``; InputError (one line) on any bad argument."""
    from scenes import SCENES

    if scene not in SCENES:
        raise InputError(f"unknown scene {scene!r}; built-in scenes: {', '.join(SCENES)}")
    if rig not in RIGS:
        raise InputError(f"unknown rig {rig!r}; use one of: {', '.join(RIGS)}")
    if views < 1 or test_views < 0:
        raise InputError(f"need --views >= 1 and --test-views >= 0, got {views} and {test_views}")
    if res < 8:
        raise InputError(f"--res must be at least 8 pixels, got {res}")
    if spp is not None and (spp < 4 or 4 ** round(math.log(spp, 4)) != spp):
        raise InputError(f"--spp must be a power of 4 (4, 16, 64, 256, 1024) for the {SAMPLER} sampler, got {spp}")
    return SCENES[scene]


def check_replaceable(out: Path) -> None:
    """InputError unless ``out`` is absent, an empty folder, or an earlier synth dataset and nothing else."""
    if out.exists() and not out.is_dir():
        raise InputError(f"output {out} exists and is not a folder")
    if not out.is_dir() or not any(out.iterdir()):
        return
    try:
        ours = dataset_files(json.loads((out / "manifest.json").read_text()))
    except (OSError, ValueError, AttributeError, TypeError):
        raise InputError(f"output folder {out} is not empty and holds no synth dataset; choose another") from None
    others = sorted(p.relative_to(out).as_posix() + ("/" if p.is_dir() else "") for p in out.rglob("*")
                    if p.relative_to(out).as_posix() not in ours | set(FOLDERS) and not _holds_files(p))
    if others:
        more = f" and {len(others) - 1} more" if len(others) > 1 else ""
        raise InputError(f"output folder {out} holds files radiance synth did not write ({others[0]}{more}); move "
                         "them out or choose another folder")


def _holds_files(path: Path) -> bool:
    """Whether ``path`` is a folder with a file somewhere inside (those files are then named instead)."""
    return path.is_dir() and any(p.is_file() for p in path.rglob("*"))


def temp_folder(out: Path) -> Path:
    """A fresh temporary folder beside ``out``; InputError naming the folder when it cannot be made or
    ``out`` may not be replaced (check_replaceable)."""
    check_replaceable(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    except OSError as exc:
        raise InputError(f"cannot write the output folder {out}: {exc.strerror or exc}") from None


def move_into_place(tmp: Path, out: Path) -> None:
    """Replace ``out`` (absent, empty, or an earlier synth dataset and nothing else: check_replaceable) by
    ``tmp`` with renames; checked again here, since files may have arrived while ``tmp`` was rendered."""
    check_replaceable(out)
    old = None
    if out.exists():
        old = out.with_name(f".{out.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        out.rename(old)
    tmp.rename(out)
    if old is not None:
        shutil.rmtree(old)


def synthesize(scene: str, out, views: int = 100, test_views: int = 25, res: int = 200, spp: int | None = None,
               rig: str = "hemisphere", seed: int = 0) -> Path:
    """Render a dataset of built-in ``scene`` into folder ``out`` (layout in the module docstring).

    views, test_views: training and held-out view counts; res: image width = height (pixels);
    spp: samples per pixel (a power of 4, at least 4; None = the scene's default);
    rig: orbit, hemisphere or forward; seed: seeds the rig's poses and the renders.
    Returns the folder. Raises InputError on bad arguments or an unwritable ``out``.
    """
    import mitsuba as mi
    from tqdm import tqdm

    from radiance.errors import Interrupted
    from radiance.train.signals import stop_requests

    spec = check_args(scene, views, test_views, res, spp, rig)
    spp = spec.spp if spp is None else spp
    out = Path(out)
    cams = make_views(spec, rig, views, test_views, res, seed)
    tmp = temp_folder(out)
    try:
        for folder in FOLDERS:
            (tmp / folder).mkdir()
        mi_scene = load_scene(spec, next(iter(cams.values()))[0], spp)
        params = mi.traverse(mi_scene)
        bounds = {}
        # SIGINT / SIGTERM noted and acted on between views: a KeyboardInterrupt raised inside Mitsuba's
        # render was seen lost (the render went on for minutes after Ctrl-C)
        with stop_requests() as request:
            for name, (cam, view_sd) in tqdm(cams.items(), desc=f"synth {scene}", unit="view"):
                depth = depth_map(mi_scene, cam)
                write_view(tmp, name, render_view(mi_scene, params, cam, view_sd), depth)
                bounds[name] = near_far(depth, cam, spec.bbox)
                if request.signum:
                    raise Interrupted(request.signum)
        settings = {"rig": rig, "seed": seed, "width": res, "height": res, "spp": spp}
        write_metadata(tmp, spec, {n: c for n, (c, _) in cams.items()}, bounds, settings)
        move_into_place(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
