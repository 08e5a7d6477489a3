"""What every format scanner returns (a Plan: cameras and image files, before pixels are read), and the
checks all formats share: LLFF's hold-out split, cameras fitted to their images' real size, sane cameras.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from radiance.camera import Camera
from radiance.data.lens import Distortion
from radiance.errors import InputError

HOLDOUT_EVERY = 8  # LLFF / mip-NeRF 360 convention
MAX_SIDE = 65536  # pixels: the largest image side a dataset may declare (JPEG's limit is 65535)
MAX_FOV_DEG = 170.0  # a rectilinear lens this wide is already extreme; wider means a wrong focal or size


@dataclass(frozen=True)
class Plan:
    """A folder's contents before its pixels are read.

    format: 'synth', 'llff', 'transforms' or 'colmap'; source, split_rule: words for describe().
    paths: (N,) image files; names: (N,) as radiance.data.Dataset names them; cameras: (N,) Camera at those
    files' resolution; train, test: int64 indices; factor: the box-average still to apply (1 when an images_N/
    folder already holds downscaled photos); bbox: (2, 3) world box the format gives (synth), or None;
    bounds: (N, 2) near/far (world units), or None; background: (3,) sRGB the format gives (synth), or None;
    points: (P, 3) sparse world points (COLMAP), or None; distortion: (N,) each photo's lens distortion
    (radiance.data.lens.Distortion, None for a pinhole photo), or None when no photo has any.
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
    distortion: tuple[Distortion | None, ...] | None = None


def holdout(n: int, every: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, test) int64 indices of ``n`` images with index % every == 0 held out."""
    idx = np.arange(n, dtype=np.int64)
    held = idx % every == 0
    return idx[~held], idx[held]


def fit_camera(cam: Camera, size: tuple[int, int], image: Path, where: str) -> Camera:
    """``cam`` resized to the (width, height) its image really has; InputError for another aspect ratio, or
    for a field of view wider than MAX_FOV_DEG (``where``: the file and row or frame the camera came from).

    A whole-image resize maps u to u * w / W (and v alike), so the intrinsics scale per axis.
    """
    w, h = size
    if (w, h) != (cam.width, cam.height):
        if abs(w * cam.height - h * cam.width) > max(cam.width, cam.height):  # more than a pixel's rounding
            raise InputError(f"{image} is {w}x{h} but its camera is {cam.width}x{cam.height} (another aspect "
                             f"ratio); use the images the poses were made from")
        sx, sy = w / cam.width, h / cam.height
        cam = replace(cam, fx=cam.fx * sx, fy=cam.fy * sy, cx=cam.cx * sx, cy=cam.cy * sy, width=w, height=h)
    fov_x, fov_y = (math.degrees(a) for a in cam.fov)
    if max(fov_x, fov_y) > MAX_FOV_DEG:
        raise InputError(f"{where}: a field of view of {fov_x:.1f} x {fov_y:.1f} deg (fx {cam.fx:.2f}, fy "
                         f"{cam.fy:.2f} px for {w}x{h} px images) is wider than a pinhole camera's "
                         f"{MAX_FOV_DEG:.0f}; check the focal length and image size it gives")
    return cam


def is_image_side(value) -> bool:
    """Whether ``value`` can be an image side: a whole number of pixels in 1..MAX_SIDE (a bool cannot)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) \
        and math.isfinite(value) and value == int(value) and 1 <= value <= MAX_SIDE
