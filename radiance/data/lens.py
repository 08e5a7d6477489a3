"""Lens distortion: photos taken through OpenCV's radial-tangential lens model, resampled once on load to the
pinhole camera with the same intrinsics (fx, fy, cx, cy, width, height), which is what radiance fits.

The model (OpenCV's, and instant-ngp's transforms.json keys k1 k2 k3 p1 p2), on normalised pinhole
coordinates x = (u - cx) / fx, y = (v - cy) / fy with r^2 = x^2 + y^2:

    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y

and the photo shows at pixel (fx x_d + cx, fy y_d + cy) what the pinhole camera shows at (u, v). So each
output pixel centre is mapped forward through the model and the photo is sampled there bilinearly: no
inverse of the model is needed. Output pixels that land outside the photo (the corners, for pincushion
distortion) take the nearest edge pixel's colour.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from radiance.camera import Camera


@dataclass(frozen=True)
class Distortion:
    """OpenCV radial (k1, k2, k3) and tangential (p1, p2) coefficients of a pinhole camera; unitless, on
    normalised image coordinates (see the module docstring)."""

    k1: float = 0.0
    k2: float = 0.0
    k3: float = 0.0
    p1: float = 0.0
    p2: float = 0.0

    @property
    def is_zero(self) -> bool:
        return not any((self.k1, self.k2, self.k3, self.p1, self.p2))

    def describe(self) -> str:
        """The non-zero coefficients, e.g. 'k1 -0.05, p1 0.001'."""
        return ", ".join(f"{k} {v:g}" for k, v in vars(self).items() if v != 0) or "none"


def distort(d: Distortion, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x_d, y_d): where normalised pinhole coordinates (x, y) (arrays of one shape) land through the lens."""
    r2 = x * x + y * y
    radial = 1 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3))
    return (x * radial + 2 * d.p1 * x * y + d.p2 * (r2 + 2 * x * x),
            y * radial + d.p1 * (r2 + 2 * y * y) + 2 * d.p2 * x * y)


@lru_cache(maxsize=8)
def _source_pixels(d: Distortion, fx: float, fy: float, cx: float, cy: float, width: int, height: int):
    """(v, u) float64 (H, W) continuous photo coordinates each output pixel centre samples (read-only)."""
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    xd, yd = distort(d, (u - cx) / fx, (v - cy) / fy)
    out = (fy * yd + cy, fx * xd + cx)
    for a in out:
        a.setflags(write=False)
    return out


def undistort(image: np.ndarray, cam: Camera, d: Distortion) -> np.ndarray:
    """(H, W, C) float32 pinhole image with ``cam``'s intrinsics from the (H, W, C) photo taken through
    ``cam`` with lens distortion ``d``: each pixel bilinearly sampled where the lens put it."""
    h, w = image.shape[:2]
    if (cam.width, cam.height) != (w, h):
        raise ValueError(f"the image is {w}x{h} but its camera is {cam.width}x{cam.height}")
    v, u = _source_pixels(d, cam.fx, cam.fy, cam.cx, cam.cy, w, h)
    # pixel centres sit at half-integers: array index = coordinate - 0.5, clamped to the photo
    fu, fv = np.clip(u - 0.5, 0, w - 1), np.clip(v - 0.5, 0, h - 1)
    u0, v0 = (np.minimum(f.astype(np.int64), max(n - 2, 0)) for f, n in ((fu, w), (fv, h)))  # left/top
    u1, v1 = np.minimum(u0 + 1, w - 1), np.minimum(v0 + 1, h - 1)
    a, b = (fu - u0)[..., None].astype(np.float32), (fv - v0)[..., None].astype(np.float32)
    top = image[v0, u0] * (1 - a) + image[v0, u1] * a
    bottom = image[v1, u0] * (1 - a) + image[v1, u1] * a
    return (top * (1 - b) + bottom * b).astype(np.float32)
