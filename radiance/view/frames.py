"""What each browser is shown: its viewpoint as a Camera, and which frame is due when.

viser reports a browser's camera in OpenCV axes (+x right, +y down, +z forward), as radiance.camera does:
``wxyz`` is the rotation of world_from_cam as a (w, x, y, z) quaternion, ``position`` the camera centre
(world units), ``fov_y`` the vertical field of view (radians), ``width`` x ``height`` the canvas (device
pixels). viser stretches the background image over the whole canvas, so frames keep its aspect ratio.

While the camera moves a frame is drawn small (``preview`` pixels on its long side), so it keeps up; once
the camera has rested SETTLE_S it is drawn again at full size. The first frame a browser gets is full size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from radiance.camera import Camera
from radiance.render.interpolate import rotation

SETTLE_S = 0.3  # seconds without a camera message before the full-size frame


@dataclass(frozen=True)
class ViewPoint:
    """A browser's camera as viser reports it (see the module docstring); tuples, so it compares by value."""

    position: tuple[float, float, float]
    wxyz: tuple[float, float, float, float]
    fov_y: float
    width: int
    height: int


def frame_camera(view: ViewPoint, long_side: int) -> Camera:
    """The Camera of ``view``'s canvas scaled to ``long_side`` pixels on its long side (never above the
    canvas's own size), square pixels, principal point at the centre."""
    long_side = min(long_side, max(view.width, view.height))
    scale = long_side / max(view.width, view.height)
    w, h = max(1, round(view.width * scale)), max(1, round(view.height * scale))
    f = 0.5 * h / math.tan(0.5 * view.fov_y)
    world_from_cam = np.eye(4)
    world_from_cam[:3, :3], world_from_cam[:3, 3] = rotation(view.wxyz), view.position
    return Camera(world_from_cam, f, f, 0.5 * w, 0.5 * h, w, h)


@dataclass(frozen=True)
class Shown:
    """The frame a browser has: its viewpoint, the version of the field drawn, its long side (pixels)."""

    view: ViewPoint
    version: int
    long_side: int


@dataclass
class Schedule:
    """One browser's frames: its latest viewpoint, when it last moved (seconds, any monotonic clock), and
    the frame it was last sent."""

    view: ViewPoint | None = None
    moved_at: float = -math.inf
    shown: Shown | None = None

    def move(self, view: ViewPoint, now: float) -> None:
        """Note the viewpoint viser reported at ``now`` (a repeat of the same one is no move)."""
        if view != self.view:
            self.view, self.moved_at = view, now

    def due(self, now: float, version: int, full: int, preview: int) -> int | None:
        """Long side of the frame to draw now for field ``version``, or None when the browser is up to date
        (or its preview is, and the camera has not rested long enough for the full frame)."""
        if self.view is None:
            return None
        shown = self.shown
        if shown is None:
            return full
        current = shown.view == self.view and shown.version == version
        if current and shown.long_side == full:
            return None
        if now - self.moved_at >= SETTLE_S:
            return full
        return None if current else preview

    def wake_at(self, version: int, full: int) -> float | None:
        """When a full frame falls due without another move (the camera at rest), or None."""
        if self.view is None or self.shown == Shown(self.view, version, full):
            return None
        return self.moved_at + SETTLE_S
