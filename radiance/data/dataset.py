"""Dataset: cameras + images + split, read from LLFF, transforms.json, COLMAP and synth folders.

Images are (N, H, W, 3) float32 in [0, 1], sRGB-encoded as the photos store them (8-bit values / 255,
16-bit / 65535: radiance.data.pixels); fields are fitted to, and PSNR is measured on, these values, as NeRF
benchmarks do. Linear EXRs that `radiance synth` writes beside its PNGs are for users, not the loaders.

Formats, detected from a folder's files in this order (one module each):

- synth (radiance.data.synth): manifest.json (split, bbox, background), transforms.json (cameras),
  images/*.png, poses_bounds.npy (near/far);
- colmap (radiance.data.colmap): sparse/0/ (or sparse/) with PINHOLE/SIMPLE_PINHOLE cameras + images/ (every
  8th held out; near/far from the points each image sees). First since it holds the intrinsics exactly, lists
  only the registered photos and gives near/far (`radiance poses` writes it beside poses_bounds.npy and
  transforms.json); a model that does not load (LLFF's benchmark folders keep their distorted one) yields to
  the formats below;
- transforms (radiance.data.transforms): NeRF-synthetic transforms_train.json + transforms_test.json
  (transforms_val.json is not read), or one instant-ngp transforms.json (frames sorted by image path, every
  8th held out);
- llff (radiance.data.llff): poses_bounds.npy + images/ (or images_N/ for downscale N) (every 8th held out).

"Every 8th held out" is LLFF's convention: index % 8 == 0 of the name-sorted list is the test set.
An image whose size differs from its camera's by a whole-image resize (same aspect ratio: LLFF's
images_N, downsized photos) gets its camera resized with it, u -> u * w / W, as LLFF's loader does.
Photos with lens distortion (transforms.json's k1 k2 k3 p1 p2) are resampled to their pinhole camera as
they load (radiance.data.lens): a Dataset holds pinhole images only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from radiance.camera import Camera
from radiance.data.colmap import scan_colmap, sparse_dir
from radiance.data.llff import scan_llff
from radiance.data.masks import masks_for
from radiance.data.pixels import background_colour, read_images
from radiance.data.plan import Plan, holdout
from radiance.data.readers import one_line
from radiance.data.synth import scan_synth
from radiance.data.transforms import scan_transforms
from radiance.errors import InputError
from radiance.frame import SceneFrame, resolve

EXPECTED = ("manifest.json (radiance synth), transforms.json or transforms_train.json (NeRF), "
            "poses_bounds.npy + images/ (LLFF) or sparse/0/cameras.bin + images/ (COLMAP)")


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
    mask_convention: how the --masks files were found (e.g. '<stem>.jpg per photo (JPEG, thresholded at
        0.5)'; radiance.data.masks), or None without masks.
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
    mask_convention: str | None = None

    @property
    def height(self) -> int:
        return self.images.shape[1]

    @property
    def width(self) -> int:
        return self.images.shape[2]


def load_dataset(path, downscale: int = 1, holdout_every: int | None = None,
                 background=(1.0, 1.0, 1.0), center=None, radius=None, up=None, masks=None,
                 progress: bool = True) -> Dataset:
    """Read a dataset folder; its format (synth, LLFF, transforms.json, COLMAP) is detected from its files.

    downscale: whole number N; images are cropped to multiples of N and N x N box-averaged, cameras follow
        (Camera.scaled). For LLFF, an existing images_N/ folder is used instead.
    holdout_every: K holds out index % K == 0 instead of the format's own split.
    background: (3,) sRGB in [0, 1] that RGBA images are composited over (white: NeRF-synthetic's).
    center (3,), radius, up (3,): override the scene frame found from the cameras (radiance.frame.resolve).
    masks: folder of per-photo object masks (radiance.data.masks): photos are composited over ``background``,
        which then counts as known.
    progress: a progress bar on stderr (a terminal only) while many images decode.
    Raises InputError (one line naming the file and the fix) on any bad input.
    """
    root = Path(path)
    factor = _whole_number(downscale, "downscale", 1)
    plan = scan(root, factor)
    frame, bbox = scene_frame(root, plan, center, radius, up)
    train, test = _split(root, plan, holdout_every)
    cam0 = _check_factor(root, plan, factor)
    bg = background_colour(background)
    masked, convention = masks_for(masks, plan.names, bg, (cam0.width, cam0.height)) if masks is not None \
        else (None, None)
    images, composited = read_images(plan.paths, bg, plan.factor, masked, plan.cameras, plan.distortion, progress)
    cameras = tuple(c.scaled(plan.factor) for c in plan.cameras) if plan.factor > 1 else plan.cameras
    known_bg = bg.astype(np.float64) if composited or masks is not None else plan.background
    return Dataset(root, plan.format, plan.names, cameras, images, train, test, bbox, plan.bounds, known_bg, frame,
                   convention)


def training_size(path, downscale: int = 1, holdout_every: int | None = None) -> tuple[int, int, int, int]:
    """(training images, all images, width, height in pixels after ``downscale``) of a dataset folder, from
    its files' headers (no pixels decoded); InputError as load_dataset."""
    root = Path(path)
    plan = scan(root, _whole_number(downscale, "downscale", 1))
    train, _ = _split(root, plan, holdout_every)
    cam = _check_factor(root, plan, downscale).scaled(plan.factor)
    return len(train), len(plan.names), cam.width, cam.height


def scan(root: Path, downscale: int) -> Plan:
    """Detect the format of ``root`` (see the module docstring for the order) and plan its loading."""
    _check_folder(root)
    if (root / "manifest.json").is_file():
        return scan_synth(root, downscale)
    others = []
    if (root / "transforms_train.json").is_file() or (root / "transforms.json").is_file():
        others.append(scan_transforms)
    if (root / "poses_bounds.npy").is_file():
        others.append(scan_llff)
    if sparse_dir(root) is not None:
        try:
            return scan_colmap(root, downscale)
        except InputError:  # e.g. LLFF benchmark folders keep the distorted model their rows were made from
            if not others:
                raise
    if others:
        return others[0](root, downscale)
    hint = "; to pose photos run `radiance poses PHOTOS --out SCENE`" if (root / "images").is_dir() else ""
    raise InputError(f"{root}: unknown dataset format; expected {EXPECTED}{hint}")


def scene_frame(root: Path, plan: Plan, center=None, radius=None, up=None):
    """(SceneFrame or None, (2, 3) bbox or None) of a plan, overrides applied; InputError on a bad override."""
    try:
        return resolve(plan.cameras, plan.points, plan.bounds, plan.bbox, center, radius, up)
    except ValueError as exc:
        raise InputError(f"{root}: {exc} (--center X,Y,Z, --radius R, --up X,Y,Z)") from None


def _check_folder(root: Path) -> None:
    """InputError unless ``root`` is a folder with at least one non-hidden entry."""
    if not root.exists():
        raise InputError(f"{root} does not exist; give a dataset folder holding {EXPECTED}")
    if not root.is_dir():
        raise InputError(f"{root} is not a folder; give the dataset folder that holds {EXPECTED}")
    try:
        empty = not any(not p.name.startswith(".") for p in root.iterdir())
    except OSError as exc:
        raise InputError(f"{root}: cannot list the folder ({one_line(exc)})") from None
    if empty:
        raise InputError(f"{root} is empty; expected {EXPECTED}")


def _check_factor(root: Path, plan: Plan, downscale: int) -> Camera:
    """The plan's first camera; InputError when ``downscale`` would leave its images no pixels."""
    cam0 = plan.cameras[0]
    if min(cam0.width, cam0.height) < plan.factor:
        raise InputError(f"downscale {downscale} is larger than the {cam0.width}x{cam0.height} images in {root}")
    return cam0


def _split(root: Path, plan: Plan, holdout_every: int | None) -> tuple[np.ndarray, np.ndarray]:
    """The plan's split, or the holdout_every override; InputError when nothing is left to train on."""
    train, test = plan.train, plan.test
    if holdout_every is not None:
        train, test = holdout(len(plan.names), _whole_number(holdout_every, "holdout_every", 2))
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
