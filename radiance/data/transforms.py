"""transforms.json folders: NeRF-synthetic (transforms_train.json + transforms_test.json) or instant-ngp
(one transforms.json, frames sorted by image path, every 8th held out).

Each frame's intrinsics (w, h, fl_x, fl_y, cx, cy, camera_angle_x/_y; per frame, else the file's) and
transform_matrix are checked before they become a Camera: sizes whole numbers in 1..MAX_SIDE px, focal
lengths positive, angles in (0, pi), everything finite, the matrix rigid. radiance fits pinhole cameras:
OpenCV radial-tangential distortion (k1, k2, k3, p1, p2; per frame, else the file's) is honoured by
undistorting the photos on load (radiance.data.lens); a fisheye camera (camera_model OPENCV_FISHEYE,
is_fisheye, or a k4, which only the fisheye model has) is refused, not dropped: undistort those photos
first. file_path entries must lead to images inside the dataset folder.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from radiance.camera import Camera, from_transforms_frame
from radiance.data.lens import Distortion
from radiance.data.pixels import common_size
from radiance.data.plan import HOLDOUT_EVERY, MAX_SIDE, Plan, fit_camera, holdout, is_image_side
from radiance.data.readers import IMAGE_EXTS, inside, read_json, why
from radiance.errors import InputError

DISTORTION_KEYS = ("k1", "k2", "k3", "p1", "p2")  # OpenCV's radial-tangential model (radiance.data.lens)
FISHEYE_KEYS = ("k4",)  # instant-ngp writes k4 only for OPENCV_FISHEYE cameras
PINHOLE_MODELS = ("PINHOLE", "SIMPLE_PINHOLE", "OPENCV", "SIMPLE_RADIAL", "RADIAL")  # with k1 k2 k3 p1 p2 at most
UNDISTORT = "undistort the photos first (`radiance poses PHOTOS --out SCENE` writes undistorted images)"


@dataclass(frozen=True)
class Frame:
    """One transforms.json frame: the file it came from, that file's content, its index and image."""

    json_path: Path
    meta: dict
    index: int
    frame: dict
    image: Path

    @property
    def where(self) -> str:
        return f"{self.json_path}: frame {self.index} ({self.frame.get('file_path')})"


def scan_transforms(root: Path, downscale: int) -> Plan:
    """Plan of a NeRF-synthetic (transforms_{train,test}.json) or instant-ngp (transforms.json) folder."""
    if (root / "transforms_train.json").is_file():
        groups = [frames(root / f"transforms_{s}.json", root) for s in ("train", "test")
                  if (root / f"transforms_{s}.json").is_file()]
        entries = [e for g in groups for e in g]
        n_train = len(groups[0])
        train, test = np.arange(n_train, dtype=np.int64), np.arange(n_train, len(entries), dtype=np.int64)
        source = " + ".join(f"transforms_{s}.json" for s in ("train", "test")[:len(groups)])
        rule = "from transforms_train.json / transforms_test.json"
    else:
        entries = sorted(frames(root / "transforms.json", root), key=lambda e: e.image)
        train, test = holdout(len(entries), HOLDOUT_EVERY)
        source, rule = "transforms.json", "every 8th held out"
    paths = tuple(e.image for e in entries)
    size = common_size(paths)
    cams = tuple(frame_camera(e, size) for e in entries)
    names = tuple(Path(os.path.relpath(p, root)).as_posix() for p in paths)
    return Plan("transforms", source, paths, names, cams, train, test, rule, downscale,
                distortion=lens_distortion(entries))


def frames(path: Path, root: Path) -> list[Frame]:
    """The frames of one transforms*.json, each with its image file (inside ``root``) resolved."""
    meta = read_json(path)
    out = []
    for i, frame in enumerate(frame_list(path, meta)):
        if not isinstance(frame, dict) or not isinstance(frame.get("file_path"), str):
            raise InputError(f"{path}: frame {i} has no file_path (a string naming its image)")
        out.append(Frame(path, meta, i, frame, _frame_image(path, root, i, frame["file_path"])))
    return out


def frame_list(path: Path, meta: dict) -> list:
    """meta['frames'], or InputError when it is missing or empty."""
    found = meta.get("frames")
    if not isinstance(found, list) or not found:
        raise InputError(f"{path} has no 'frames' list (or it is empty)")
    return found


def _frame_image(json_path: Path, root: Path, index: int, file_path: str) -> Path:
    """The image of a frame's file_path, relative to the JSON's folder; a missing extension is looked up
    (NeRF-synthetic writes './train/r_0' for train/r_0.png). InputError when it resolves outside ``root``."""
    p = json_path.parent / file_path
    outside = InputError(f"{json_path}: frame {index}'s file_path {file_path} leads outside {root}; keep the "
                         f"images inside the dataset folder")
    if not inside(root, p):
        raise outside
    candidates = [p] if p.suffix.lower() in IMAGE_EXTS else [p] + [p.with_name(p.name + e) for e in IMAGE_EXTS]
    for c in candidates:
        if c.is_file():
            if not inside(root, c):  # a symlink out of the folder
                raise outside
            return c
    tried = p.name if len(candidates) == 1 else f"{p.name} with {'/'.join(IMAGE_EXTS)}"
    raise InputError(f"{json_path}: frame {index}'s image {file_path} is missing (looked for {tried})")


def frame_camera(entry: Frame, size: tuple[int, int]) -> Camera:
    """Camera of a transforms.json frame, fitted to its (width, height) image; InputError on bad content."""
    problem = _lens_problem(entry.frame) or _lens_problem(entry.meta) or _intrinsics_problem(entry)
    if problem:
        raise InputError(f"{entry.where}: {problem}")
    try:
        cam = from_transforms_frame(entry.meta, entry.frame, size)
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{entry.where}: {why(exc)}") from None
    return fit_camera(cam, size, entry.image, entry.where)


def _shown(value) -> str:
    """A JSON value as the message quotes it: numbers short (1.7e+12), anything else as its repr."""
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    return f"{value:g}" if number else repr(value)


def lens_distortion(entries) -> tuple[Distortion | None, ...] | None:
    """Each frame's Distortion (its own coefficients, else its file's; None for a plain pinhole), or None
    when no frame has any. The frames' lenses were checked by frame_camera."""
    found = []
    for e in entries:
        d = Distortion(**{k: float(e.frame.get(k, e.meta.get(k, 0.0))) for k in DISTORTION_KEYS})
        found.append(None if d.is_zero else d)
    return tuple(found) if any(d is not None for d in found) else None


def _lens_problem(source: dict) -> str | None:
    """Why the frame or file ``source`` describes a lens radiance does not model, or None."""
    model = source.get("camera_model")
    if model is not None and model not in PINHOLE_MODELS or source.get("is_fisheye"):
        return f"camera_model {model or 'fisheye'} is not a pinhole camera; {UNDISTORT}"
    bad = [f"{k} = {_shown(source[k])} must be a finite number" for k in DISTORTION_KEYS
           if k in source and not _number(source[k])]
    bad += [f"{k} = {_shown(source[k])} is a fisheye coefficient (OPENCV_FISHEYE), which radiance does not model"
            for k in FISHEYE_KEYS if k in source and source[k] != 0]
    if bad:
        fisheye = any(k in source and source[k] != 0 for k in FISHEYE_KEYS)
        return f"lens distortion {', '.join(bad)}" + (f"; {UNDISTORT}" if fisheye else "")
    return None


def _number(value) -> bool:
    """Whether a JSON value is a finite number (a bool is not)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


INTRINSICS = (  # key, test, what the value must be
    *((k, is_image_side, f"a whole number of pixels in 1..{MAX_SIDE}") for k in ("w", "h")),
    *((k, lambda v: _number(v) and v > 0, "a positive, finite focal length in pixels") for k in ("fl_x", "fl_y")),
    *((k, _number, "a finite number of pixels") for k in ("cx", "cy")),
    *((k, lambda v: _number(v) and 0 < v < math.pi, "an angle in radians between 0 and pi")
      for k in ("camera_angle_x", "camera_angle_y")),
)


def _intrinsics_problem(entry: Frame) -> str | None:
    """Why a frame's intrinsics (its own, else its file's) or transform_matrix cannot make a Camera, or None."""
    for key, test, what in INTRINSICS:
        value = entry.frame.get(key, entry.meta.get(key))
        if value is not None and not test(value):
            return f"{key} = {_shown(value)} must be {what}"
    try:
        square = np.asarray(entry.frame.get("transform_matrix"), dtype=np.float64).shape == (4, 4)
    except (TypeError, ValueError):
        square = False
    return None if square else "transform_matrix must be a 4x4 matrix of numbers (camera-to-world, OpenGL axes)"
