"""Dataset: cameras + images + split, read from LLFF, transforms.json, COLMAP and synth folders.

Images are (N, H, W, 3) float32 in [0, 1], sRGB-encoded as the photos store them (PNG/JPEG values / 255);
fields are fitted to, and PSNR is measured on, these values, as NeRF benchmarks do. Linear EXRs that
`radiance synth` writes beside its PNGs are for users, not the loaders.

Formats, detected from a folder's files in this order:

- synth: manifest.json (split, bbox, background), transforms.json (cameras), images/*.png,
  poses_bounds.npy (near/far);
- colmap: sparse/0/ (or sparse/) with PINHOLE/SIMPLE_PINHOLE cameras + images/ (every 8th held out; near/far
  from the points each image sees). First since it holds the intrinsics exactly, lists only the registered
  photos and gives near/far (`radiance poses` writes it beside poses_bounds.npy and transforms.json); a
  model that does not load (LLFF's benchmark folders keep their distorted one) yields to the formats below;
- transforms: NeRF-synthetic transforms_train.json + transforms_test.json (transforms_val.json is not
  read), or one instant-ngp transforms.json (frames sorted by image path, every 8th held out);
- llff: poses_bounds.npy + images/ (or images_N/ for downscale N) (every 8th held out).

"Every 8th held out" is LLFF's convention: index % 8 == 0 of the name-sorted list is the test set.
An image whose size differs from its camera's by a whole-image resize (same aspect ratio: LLFF's
images_N, downsized photos) gets its camera resized with it, u -> u * w / W, as LLFF's loader does.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import PIL.Image
import PIL.ImageOps

from radiance.camera import Camera, from_llff_rows, from_transforms_frame, project
from radiance.errors import InputError
from radiance.data.masks import masks_for
from radiance.frame import SceneFrame, resolve
from radiance.frame import describe as frame_text  # (named so: describe() below is this module's own)

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp")
HOLDOUT_EVERY = 8  # LLFF / mip-NeRF 360 convention
ORIENTATION_TAG = 0x0112  # EXIF orientation; values 5-8 rotate by 90 degrees and so swap width and height
EXPECTED = ("manifest.json (radiance synth), transforms.json or transforms_train.json (NeRF), "
            "poses_bounds.npy + images/ (LLFF) or sparse/0/cameras.bin + images/ (COLMAP)")
IMAGE_ERRORS = (OSError, SyntaxError, ValueError, PIL.Image.DecompressionBombError)


@dataclass(frozen=True)
class Dataset:
    """A posed image set and its train/test split.

    root: the folder it was read from; format: 'synth', 'llff', 'transforms' or 'colmap'.
    names: (N,) image file names, in the order of cameras and images: relative to the image folder
        (images/ or images_N/), or to root for transforms.json (e.g. 'train/r_0.png').
    cameras: (N,) Camera, OpenCV axes, world units.
    images: (N, H, W, 3) float32 sRGB-encoded in [0, 1] (RGBA already composited over the background).
    train, test: int64 indices into names; disjoint.
    bbox: (2, 3) float64 world-space [min, max] of the region to model (a synth scene's exact box, else the
        frame's: radiance.frame.scene_bbox), or None when unknown.
    bounds: (N, 2) float64 near/far distance per image (world units), or None when unknown.
    background: (3,) float64 sRGB in [0, 1] known to lie behind the scene (what RGBA images were composited
        over, or a synth scene's environment), or None when the photos show a real background.
    frame: the scene frame (object centre, radius, up, forward-facing; radiance.frame), or None when unknown.
    """

    root: Path
    format: str
    names: tuple[str, ...]
    cameras: tuple[Camera, ...]
    images: np.ndarray
    train: np.ndarray
    test: np.ndarray
    bbox: np.ndarray | None = None
    bounds: np.ndarray | None = None
    background: np.ndarray | None = None
    frame: SceneFrame | None = None

    @property
    def height(self) -> int:
        return self.images.shape[1]

    @property
    def width(self) -> int:
        return self.images.shape[2]


@dataclass(frozen=True)
class _Plan:
    """A folder's contents before its pixels are read.

    paths: (N,) image files; cameras: (N,) Camera at those files' resolution; factor: the box-average
    still to apply (1 when an images_N/ folder already holds downscaled photos); source, split_rule: words
    for describe(); background: the format's own (synth); points: (P, 3) sparse world points (COLMAP).
    Other fields as in Dataset.
    """

    format: str
    source: str
    paths: tuple[Path, ...]
    names: tuple[str, ...]
    cameras: tuple[Camera, ...]
    train: np.ndarray
    test: np.ndarray
    split_rule: str
    factor: int = 1
    bbox: np.ndarray | None = None
    bounds: np.ndarray | None = None
    background: np.ndarray | None = None
    points: np.ndarray | None = None


@dataclass(frozen=True)
class _Frame:
    """One transforms.json frame: the file it came from, that file's content, its index and image."""

    json_path: Path
    meta: dict
    index: int
    frame: dict
    image: Path


# ---------------------------------------------------------------- public API

def load_dataset(path, downscale: int = 1, holdout_every: int | None = None,
                 background=(1.0, 1.0, 1.0), center=None, radius=None, up=None, masks=None) -> Dataset:
    """Read a dataset folder; its format (synth, LLFF, transforms.json, COLMAP) is detected from its files.

    downscale: whole number N; images are cropped to multiples of N and N x N box-averaged, cameras follow
        (Camera.scaled). For LLFF, an existing images_N/ folder is used instead.
    holdout_every: K holds out index % K == 0 instead of the format's own split.
    background: (3,) sRGB in [0, 1] that RGBA images are composited over (white: NeRF-synthetic's).
    center (3,), radius, up (3,): override the scene frame found from the cameras (radiance.frame.resolve).
    masks: folder of per-photo object masks (radiance.masks): photos are composited over ``background``,
        which then counts as known.
    Raises InputError (one line naming the file and the fix) on any bad input.
    """
    root = Path(path)
    factor = _whole_number(downscale, "downscale", 1)
    plan = _scan(root, factor)
    frame, bbox = _frame(root, plan, center, radius, up)
    train, test = _split(root, plan, holdout_every)
    cam0 = plan.cameras[0]
    if min(cam0.width, cam0.height) < plan.factor:
        raise InputError(f"downscale {factor} is larger than the {cam0.width}x{cam0.height} images in {root}")
    bg = _background(background)
    masked = masks_for(masks, plan.names, bg, (cam0.width, cam0.height)) if masks is not None else None
    images, composited = _read_images(plan.paths, bg, plan.factor, masked)
    cameras = tuple(c.scaled(plan.factor) for c in plan.cameras) if plan.factor > 1 else plan.cameras
    known_bg = bg.astype(np.float64) if composited else plan.background
    if masks is not None:
        known_bg = bg.astype(np.float64)
    return Dataset(root, plan.format, plan.names, cameras, images, train, test, bbox, plan.bounds, known_bg, frame)


def describe(path) -> str:
    """Multi-line summary of a dataset folder: format, images, split, cameras, bbox and near/far bounds.

    Decodes every image once (to catch unreadable ones) without keeping it. Raises InputError.
    """
    root = Path(path)
    plan = _scan(root, 1)
    with_alpha = sum(_decode(p, np.ones(3, np.float32))[1] for p in plan.paths)
    cam0 = plan.cameras[0]
    centres = np.array([c.center for c in plan.cameras])
    frame, bbox = _frame(root, plan)
    box_from = "manifest.json" if plan.bbox is not None else "the frame"
    rows = [("dataset", str(root)), ("format", f"{plan.format} ({plan.source})"),
            ("images", f"{len(plan.paths)} x {cam0.width}x{cam0.height} px"),
            ("split", f"{len(plan.train)} train, {len(plan.test)} test ({plan.split_rule})"),
            ("camera", _intrinsics_summary(plan.cameras)),
            ("centres", f"{_vec(centres.min(0))} .. {_vec(centres.max(0))} (world units)"),
            ("frame", frame_text(frame)),
            ("bbox", "unknown" if bbox is None else f"{_vec(bbox[0])} .. {_vec(bbox[1])} (from {box_from})")]
    if plan.bounds is None:
        rows.append(("near/far", "unknown"))
    else:
        near, far = plan.bounds[:, 0], plan.bounds[:, 1]
        rows.append(("near/far", f"near {near.min():.3g}..{near.max():.3g}, far {far.min():.3g}..{far.max():.3g}"
                                 " (world units)"))
    if with_alpha:
        rows.append(("alpha", f"{with_alpha} RGBA images, composited over the background (white by default)"))
    elif plan.background is not None:
        rows.append(("backdrop", f"{_vec(plan.background)} sRGB"))
    return "\n".join(f"{key:9s} {value}" for key, value in rows)


def _frame(root: Path, plan: _Plan, center=None, radius=None, up=None):
    """(SceneFrame or None, (2, 3) bbox or None) of a plan, overrides applied; InputError on a bad override."""
    try:
        return resolve(plan.cameras, plan.points, plan.bounds, plan.bbox, center, radius, up)
    except ValueError as exc:
        raise InputError(f"{root}: {exc} (--center X,Y,Z, --radius R, --up X,Y,Z)") from None


# ---------------------------------------------------------------- detection and splits

def _scan(root: Path, downscale: int) -> _Plan:
    """Detect the format of ``root`` (see the module docstring for the order) and plan its loading."""
    _check_folder(root)
    if (root / "manifest.json").is_file():
        return _scan_synth(root, downscale)
    others = []
    if (root / "transforms_train.json").is_file() or (root / "transforms.json").is_file():
        others.append(_scan_transforms)
    if (root / "poses_bounds.npy").is_file():
        others.append(_scan_llff)
    if _sparse_dir(root) is not None:
        try:
            return _scan_colmap(root, downscale)
        except InputError:  # e.g. LLFF benchmark folders keep the distorted model their rows were made from
            if not others:
                raise
    if others:
        return others[0](root, downscale)
    hint = "; to pose photos run `radiance poses PHOTOS --out SCENE`" if (root / "images").is_dir() else ""
    raise InputError(f"{root}: unknown dataset format; expected {EXPECTED}{hint}")


def _check_folder(root: Path) -> None:
    """InputError unless ``root`` is a folder with at least one non-hidden entry."""
    if not root.exists():
        raise InputError(f"{root} does not exist; give a dataset folder holding {EXPECTED}")
    if not root.is_dir():
        raise InputError(f"{root} is not a folder; give the dataset folder that holds {EXPECTED}")
    try:
        empty = not any(not p.name.startswith(".") for p in root.iterdir())
    except OSError as exc:
        raise InputError(f"{root}: cannot list the folder ({_one_line(exc)})") from None
    if empty:
        raise InputError(f"{root} is empty; expected {EXPECTED}")


def _sparse_dir(root: Path) -> Path | None:
    """The COLMAP model folder of ``root`` (sparse/0, or sparse as undistortion writes it), or None."""
    for d in (root / "sparse" / "0", root / "sparse"):
        if (d / "cameras.bin").is_file():
            return d
    return None


def _holdout(n: int, every: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, test) int64 indices of ``n`` images with index % every == 0 held out."""
    idx = np.arange(n, dtype=np.int64)
    held = idx % every == 0
    return idx[~held], idx[held]


def _split(root: Path, plan: _Plan, holdout_every: int | None) -> tuple[np.ndarray, np.ndarray]:
    """The plan's split, or the holdout_every override; InputError when nothing is left to train on."""
    train, test = plan.train, plan.test
    if holdout_every is not None:
        train, test = _holdout(len(plan.names), _whole_number(holdout_every, "holdout_every", 2))
    if len(train) == 0:
        raise InputError(f"{root}: no training images ({len(plan.names)} in all, {len(test)} held out); "
                         f"add images or hold out fewer (holdout_every)")
    return train, test


def _whole_number(value, what: str, minimum: int) -> int:
    """``value`` as an int >= minimum, else InputError."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) \
        and math.isfinite(value) and value == int(value) and value >= minimum
    if not ok:
        raise InputError(f"{what} must be a whole number >= {minimum}, got {value!r}")
    return int(value)


# ---------------------------------------------------------------- formats

def _scan_synth(root: Path, downscale: int) -> _Plan:
    """Plan of a `radiance synth` folder: split and bbox from manifest.json, cameras from transforms.json."""
    mpath = root / "manifest.json"
    manifest = _read_json(mpath)
    try:
        train_names = [_png_name(n) for n in manifest["train"]]
        test_names = [_png_name(n) for n in manifest["test"]]
        bbox = np.asarray(manifest["bbox"], dtype=np.float64).reshape(2, 3)
        backdrop = manifest.get("background")
        backdrop = None if backdrop is None else np.asarray(backdrop, dtype=np.float64).reshape(3)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{mpath}: {_why(exc)}; re-run `radiance synth`") from None
    names = sorted(train_names + test_names)
    if len(set(names)) != len(names):
        raise InputError(f"{mpath}: train and test lists repeat or share names; re-run `radiance synth`")
    paths = [root / "images" / n for n in names]
    for p in paths:
        if not p.is_file():
            raise InputError(f"{p} is missing; {mpath.name} lists it (re-run `radiance synth`)")
    tpath = root / "transforms.json"
    meta = _read_json(tpath)
    by_path = {Path(str(f.get("file_path"))).as_posix(): (i, f)
               for i, f in enumerate(_frame_list(tpath, meta)) if isinstance(f, dict)}
    size = _common_size(paths)
    cams = []
    for n, p in zip(names, paths):
        if f"images/{n}" not in by_path:
            raise InputError(f"{tpath} has no frame for images/{n}; re-run `radiance synth`")
        i, frame = by_path[f"images/{n}"]
        cams.append(_frame_camera(_Frame(tpath, meta, i, frame, p), size))
    index = {n: i for i, n in enumerate(names)}
    train = np.sort(np.array([index[n] for n in train_names], dtype=np.int64))
    test = np.sort(np.array([index[n] for n in test_names], dtype=np.int64))
    bounds = _synth_bounds(root / "poses_bounds.npy", len(names))
    return _Plan("synth", "manifest.json + transforms.json + images/", tuple(paths), tuple(names), tuple(cams),
                 train, test, "from manifest.json", downscale, bbox, bounds, backdrop)


def _synth_bounds(path: Path, n: int) -> np.ndarray | None:
    """(n, 2) near/far from a synth folder's poses_bounds.npy (rows sorted by name), None if it is absent."""
    if not path.is_file():
        return None
    rows = _load_npy(path)
    if rows.ndim != 2 or rows.shape[1] != 17 or len(rows) != n:
        raise InputError(f"{path} has shape {rows.shape} but manifest.json lists {n} images; "
                         f"expected ({n}, 17) (re-run `radiance synth`)")
    return rows[:, 15:17].astype(np.float64)


def _png_name(name) -> str:
    """A manifest image name as its PNG file name ('r_000' and 'r_000.png' both give 'r_000.png')."""
    if not isinstance(name, str):
        raise TypeError(f"image names must be strings, got {name!r}")
    return name if name.lower().endswith(".png") else name + ".png"


def _scan_transforms(root: Path, downscale: int) -> _Plan:
    """Plan of a NeRF-synthetic (transforms_{train,test}.json) or instant-ngp (transforms.json) folder."""
    if (root / "transforms_train.json").is_file():
        groups = [_frames(root / f"transforms_{s}.json") for s in ("train", "test")
                  if (root / f"transforms_{s}.json").is_file()]
        entries = [e for g in groups for e in g]
        n_train = len(groups[0])
        train, test = np.arange(n_train, dtype=np.int64), np.arange(n_train, len(entries), dtype=np.int64)
        source = " + ".join(f"transforms_{s}.json" for s in ("train", "test")[:len(groups)])
        rule = "from transforms_train.json / transforms_test.json"
    else:
        entries = sorted(_frames(root / "transforms.json"), key=lambda e: e.image)
        train, test = _holdout(len(entries), HOLDOUT_EVERY)
        source, rule = "transforms.json", "every 8th held out"
    paths = tuple(e.image for e in entries)
    size = _common_size(paths)
    cams = tuple(_frame_camera(e, size) for e in entries)
    names = tuple(Path(os.path.relpath(p, root)).as_posix() for p in paths)
    return _Plan("transforms", source, paths, names, cams, train, test, rule, downscale)


def _frames(path: Path) -> list[_Frame]:
    """The frames of one transforms*.json, each with its image file resolved."""
    meta = _read_json(path)
    out = []
    for i, frame in enumerate(_frame_list(path, meta)):
        if not isinstance(frame, dict) or "file_path" not in frame:
            raise InputError(f"{path}: frame {i} has no file_path")
        out.append(_Frame(path, meta, i, frame, _frame_image(path, i, str(frame["file_path"]))))
    return out


def _frame_list(path: Path, meta: dict) -> list:
    """meta['frames'], or InputError when it is missing or empty."""
    frames = meta.get("frames")
    if not isinstance(frames, list) or not frames:
        raise InputError(f"{path} has no 'frames' list (or it is empty)")
    return frames


def _frame_image(json_path: Path, index: int, file_path: str) -> Path:
    """The image of a frame's file_path, relative to the JSON's folder; a missing extension is looked up
    (NeRF-synthetic writes './train/r_0' for train/r_0.png)."""
    p = json_path.parent / file_path
    candidates = [p] if p.suffix.lower() in IMAGE_EXTS else [p] + [p.with_name(p.name + e) for e in IMAGE_EXTS]
    for c in candidates:
        if c.is_file():
            return c
    tried = p.name if len(candidates) == 1 else f"{p.name} with {'/'.join(IMAGE_EXTS)}"
    raise InputError(f"{json_path}: frame {index}'s image {file_path} is missing (looked for {tried})")


def _frame_camera(entry: _Frame, size: tuple[int, int]) -> Camera:
    """Camera of a transforms.json frame, fitted to its (width, height) image."""
    try:
        cam = from_transforms_frame(entry.meta, entry.frame, size)
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{entry.json_path}: frame {entry.index} ({entry.frame['file_path']}): {_why(exc)}") \
            from None
    return _fit(cam, size, entry.image)


def _scan_llff(root: Path, downscale: int) -> _Plan:
    """Plan of an LLFF folder: poses_bounds.npy rows match images/ (or images_N/) sorted by name."""
    pb = root / "poses_bounds.npy"
    folder, factor = root / "images", downscale
    if downscale > 1 and (root / f"images_{downscale}").is_dir():
        folder, factor = root / f"images_{downscale}", 1
    paths = _list_images(folder)
    try:
        cams, bounds = from_llff_rows(_load_npy(pb))
    except ValueError as exc:
        raise InputError(f"{pb}: {_one_line(exc)}; re-create it (radiance poses)") from None
    if len(cams) != len(paths):
        raise InputError(f"{pb} has {len(cams)} pose rows but {folder} has {len(paths)} images; "
                         f"it needs one row per image, in name order")
    size = _common_size(paths)
    cams = tuple(_fit(c, size, p) for c, p in zip(cams, paths))
    train, test = _holdout(len(paths), HOLDOUT_EVERY)
    return _Plan("llff", f"poses_bounds.npy + {folder.name}/", tuple(paths), tuple(p.name for p in paths), cams,
                 train, test, "every 8th held out", factor, None, bounds)


def _scan_colmap(root: Path, downscale: int) -> _Plan:
    """Plan of a COLMAP folder: a pinhole sparse model + images/; near/far from its points, as LLFF does."""
    from radiance.poses import model as colmap_model  # reads the .bin files itself (never pycolmap)

    sparse = _sparse_dir(root)
    model = colmap_model.load_sparse_model(sparse)
    if not model.names:
        raise InputError(f"{sparse}: the COLMAP model has no registered images; re-run `radiance poses`")
    folder = root / "images"
    if not folder.is_dir():
        raise InputError(f"{folder} is missing; the COLMAP model in {sparse} needs its photos there")
    paths = tuple(folder / n for n in model.names)
    for p in paths:
        if not p.is_file():
            raise InputError(f"{p} is missing; the COLMAP model in {sparse} lists it")
    size = _common_size(paths)
    cams = tuple(_fit(c, size, p) for c, p in zip(model.cameras, paths))
    train, test = _holdout(len(paths), HOLDOUT_EVERY)
    bounds = _point_bounds(model.cameras, model.points, model.point_ids_per_image)
    return _Plan("colmap", f"{sparse.relative_to(root).as_posix()}/ + images/", paths, tuple(model.names), cams,
                 train, test, "every 8th held out", downscale, None, bounds, points=model.points)


def _point_bounds(cameras, points: np.ndarray, ids_per_image) -> np.ndarray | None:
    """(N, 2) near/far per camera as LLFF's imgs2poses makes them (and colmap_model.llff_poses_bounds): the 0.1 and
    99.9 percentiles of the camera depths (world units) of the (P, 3) world points each image observes; all
    points in front of it when it observes none; None when the model has no such points."""
    out = np.empty((len(cameras), 2))
    for i, (cam, ids) in enumerate(zip(cameras, ids_per_image)):
        z = project(cam, points[ids] if len(ids) else points)[2]
        z = z if len(ids) else z[z > 0]
        if len(z) == 0:
            return None
        out[i] = np.percentile(z, [0.1, 99.9])
    return out


# ---------------------------------------------------------------- files

def _read_json(path: Path) -> dict:
    """A JSON file's top-level object; InputError naming the file when it is missing or malformed."""
    try:
        with open(path, encoding="utf-8") as f:
            meta = json.load(f)
    except FileNotFoundError:
        raise InputError(f"{path} is missing") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: invalid JSON at line {exc.lineno} ({exc.msg})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read ({_one_line(exc)})") from None
    if not isinstance(meta, dict):
        raise InputError(f"{path}: expected a JSON object at the top level")
    return meta


def _load_npy(path: Path) -> np.ndarray:
    """An .npy array (no pickles); InputError naming the file when it cannot be read."""
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise InputError(f"{path}: cannot read ({_one_line(exc)})") from None


def _list_images(folder: Path) -> list[Path]:
    """Image files in ``folder`` sorted by name; hidden and non-image files (.DS_Store, .txt, .exr) skipped."""
    if not folder.is_dir():
        raise InputError(f"{folder} is missing; put the photos in {folder.name}/ beside poses_bounds.npy")
    paths = sorted(p for p in folder.iterdir()
                   if not p.name.startswith(".") and p.suffix.lower() in IMAGE_EXTS and p.is_file())
    if not paths:
        raise InputError(f"{folder} holds no images ({'/'.join(IMAGE_EXTS)})")
    return paths


def _image_size(path: Path) -> tuple[int, int]:
    """(width, height) of an image after its EXIF orientation, from the file's header only."""
    try:
        with PIL.Image.open(path) as im:
            w, h = im.size
            if im.getexif().get(ORIENTATION_TAG, 1) in (5, 6, 7, 8):
                w, h = h, w
    except PIL.UnidentifiedImageError:
        raise InputError(f"{path}: not an image Pillow can read (corrupt, or an unknown format); "
                         f"replace or remove it") from None
    except IMAGE_ERRORS as exc:
        raise InputError(f"{path}: not a readable image ({_one_line(exc)}); replace or remove it") from None
    return w, h


def _common_size(paths) -> tuple[int, int]:
    """The (width, height) all images share; InputError naming the first that differs."""
    sizes = [_image_size(p) for p in paths]
    for p, s in zip(paths, sizes):
        if s != sizes[0]:
            raise InputError(f"{p} is {s[0]}x{s[1]} but {paths[0].name} is {sizes[0][0]}x{sizes[0][1]}; "
                             f"all images must have one size")
    return sizes[0]


def _fit(cam: Camera, size: tuple[int, int], path: Path) -> Camera:
    """``cam`` resized to the (width, height) its image really has; InputError for another aspect ratio.

    A whole-image resize maps u to u * w / W (and v alike), so the intrinsics scale per axis.
    """
    w, h = size
    if (w, h) == (cam.width, cam.height):
        return cam
    if abs(w * cam.height - h * cam.width) > max(cam.width, cam.height):  # more than a pixel's rounding
        raise InputError(f"{path} is {w}x{h} but its camera is {cam.width}x{cam.height} (another aspect ratio); "
                         f"use the images the poses were made from")
    sx, sy = w / cam.width, h / cam.height
    return replace(cam, fx=cam.fx * sx, fy=cam.fy * sy, cx=cam.cx * sx, cy=cam.cy * sy, width=w, height=h)


# ---------------------------------------------------------------- pixels

def _background(background) -> np.ndarray:
    """(3,) float32 sRGB background in [0, 1]; InputError otherwise."""
    try:
        bg = np.asarray(background, dtype=np.float32).reshape(3)
    except (TypeError, ValueError):
        raise InputError(f"background must be 3 numbers in [0, 1], got {background!r}") from None
    if not np.all((bg >= 0) & (bg <= 1)):
        raise InputError(f"background must be 3 numbers in [0, 1], got {background!r}")
    return bg


def _decode(path: Path, background: np.ndarray) -> tuple[np.ndarray, bool]:
    """(H, W, 3) float32 stored values / 255 of one image, EXIF orientation applied, and whether it had alpha.

    RGBA is composited over ``background`` (3,) in sRGB space, rgb * a + bg * (1 - a), as NeRF-synthetic
    loaders do.
    """
    try:
        with PIL.Image.open(path) as im:
            im = PIL.ImageOps.exif_transpose(im)
            alpha = im.mode in ("RGBA", "LA", "PA") or "transparency" in im.info
            arr = np.asarray(im.convert("RGBA" if alpha else "RGB"))
    except IMAGE_ERRORS as exc:
        raise InputError(f"{path}: unreadable or truncated image ({_one_line(exc)}); "
                         f"replace or remove it") from None
    rgb = arr[..., :3].astype(np.float32) / 255
    if not alpha:
        return rgb, False
    a = arr[..., 3:].astype(np.float32) / 255
    return rgb * a + background * (1 - a), True


def _box_mean(img: np.ndarray, factor: int) -> np.ndarray:
    """(H // f, W // f, 3) mean of each f x f block of an (H, W, 3) image, cropped to multiples of f."""
    if factor == 1:
        return img
    h, w = img.shape[0] // factor, img.shape[1] // factor
    return img[:h * factor, :w * factor].reshape(h, factor, w, factor, 3).mean(axis=(1, 3), dtype=np.float32)


def _read_images(paths, background: np.ndarray, factor: int, masked=None) -> tuple[np.ndarray, bool]:
    """(N, H // factor, W // factor, 3) float32 images, decoded and box-averaged one at a time, and whether
    any had alpha (and so was composited over ``background``). masked(i, image): the image after its mask
    (radiance.masks), applied at full size."""
    out, composited = None, False
    for i, p in enumerate(paths):
        img, alpha = _decode(p, background)
        img = _box_mean(img if masked is None else masked(i, img), factor)
        composited |= alpha
        if out is None:
            out = np.empty((len(paths),) + img.shape, dtype=np.float32)
        if img.shape != out.shape[1:]:
            raise InputError(f"{p} decodes to {img.shape[1]}x{img.shape[0]}, unlike {paths[0].name}; "
                             f"all images must have one size")
        out[i] = img
    return out, composited


# ---------------------------------------------------------------- text

def _one_line(exc: Exception) -> str:
    """An exception's message on one line."""
    return " ".join(str(exc).split())


def _why(exc: Exception) -> str:
    """What a KeyError / TypeError / ValueError from reading parsed JSON says, on one line."""
    return f"missing key {exc}" if isinstance(exc, KeyError) else _one_line(exc)


def _vec(v) -> str:
    return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"


def _intrinsics_summary(cams) -> str:
    """One line: pinhole intrinsics (a value, or the min..max range over images) and the first camera's fov."""
    parts, all_shared = [], True
    for key in ("fx", "fy", "cx", "cy"):
        v = np.array([getattr(c, key) for c in cams])
        shared = np.ptp(v) <= 1e-9 * abs(v).max()
        all_shared &= shared
        parts.append(f"{key} {v.min():.2f}" if shared else f"{key} {v.min():.2f}..{v.max():.2f}")
    c = cams[0]
    fov_x, fov_y = (math.degrees(2 * math.atan(n / (2 * f))) for n, f in ((c.width, c.fx), (c.height, c.fy)))
    which = "" if all_shared else " (first image)"
    return f"pinhole, {', '.join(parts)} px; fov {fov_x:.1f} x {fov_y:.1f} deg{which}"
