"""nerfstudio's camera_path.json (what its viewer exports and ``ns-render camera-path`` reads) as a render path.

The file, as nerfstudio writes it:

- ``render_width``, ``render_height``: the frames' size in pixels; ``fps`` and ``seconds`` (optional here):
  the video's rate and length;
- ``camera_path``: a list of cameras, each ``camera_to_world`` (16 numbers: a 4x4 matrix flattened row by
  row; OpenGL camera axes, +x right, +y up, +z backward, as transforms.json's ``transform_matrix``) and
  ``fov`` (the vertical field of view in degrees: fy = render_height / 2 / tan(fov / 2), square pixels,
  principal point at the centre); ``aspect`` and the viewer's ``keyframes`` are not read;
- ``camera_type``, when given, must be ``perspective``.

Poses are in the dataset's world frame (the transforms.json / COLMAP coordinates the run was fitted in).
The path's cameras are keys: a render of N frames runs evenly through them by index (Catmull-Rom positions,
slerped rotations, fov linear; radiance.render.interpolate), so N = their count renders them as they are,
and the first and last frames are always the first and last cameras. By default N is fps x seconds when
both are given, else the number of cameras.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from radiance.camera import OPENGL_FROM_OPENCV, Camera, rigid_problem
from radiance.data.plan import MAX_SIDE, is_image_side
from radiance.data.readers import read_json
from radiance.errors import InputError
from radiance.render.interpolate import interpolate_poses

NERFSTUDIO = "a camera_path.json as nerfstudio's viewer exports it"


@dataclass(frozen=True)
class CameraPath:
    """A parsed camera_path.json. world_from_cam: (M, 4, 4) float64, OpenCV axes, world units; fov_y_deg:
    (M,) vertical fields of view; width, height: pixels; fps, seconds: None when the file gives none."""

    world_from_cam: np.ndarray
    fov_y_deg: np.ndarray
    width: int
    height: int
    fps: float | None
    seconds: float | None

    @property
    def frames(self) -> int:
        """Frames a render makes by default: fps x seconds when both are given, else one per camera."""
        if self.fps is not None and self.seconds is not None:
            return max(1, round(self.fps * self.seconds))
        return len(self.fov_y_deg)


def _positive(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0


def _pose(path: Path, index: int, entry) -> tuple[np.ndarray, float]:
    """(world_from_cam (4, 4) OpenCV axes, fov in degrees) of camera ``index``; InputError naming it."""
    where = f"{path}: camera_path[{index}]"
    if not isinstance(entry, dict):
        raise InputError(f"{where} is not an object with camera_to_world and fov; expected {NERFSTUDIO}")
    try:
        m = np.asarray(entry.get("camera_to_world"), dtype=np.float64)
    except (TypeError, ValueError):
        m = np.zeros(0)
    if m.size != 16:
        raise InputError(f"{where}: camera_to_world must be 16 numbers (a 4x4 matrix, row by row)")
    problem = rigid_problem(m.reshape(4, 4))
    if problem:
        raise InputError(f"{where}: camera_to_world: {problem}")
    fov = entry.get("fov")
    if not _positive(fov) or fov >= 180:
        raise InputError(f"{where}: fov = {fov!r} must be a vertical field of view in degrees, in (0, 180)")
    return m.reshape(4, 4) @ OPENGL_FROM_OPENCV, float(fov)


def read_camera_path(path) -> CameraPath:
    """The CameraPath of a camera_path.json; InputError (one line naming the file and what to fix)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"--path {path}: no such file; give {NERFSTUDIO}, or orbit, spiral or cameras")
    meta = read_json(path)
    kind = meta.get("camera_type", "perspective")
    if kind != "perspective":
        raise InputError(f"{path}: camera_type {kind!r} is not supported; radiance renders perspective cameras")
    size = [meta.get(k) for k in ("render_width", "render_height")]
    if not all(is_image_side(v) for v in size):
        raise InputError(f"{path}: render_width and render_height must be whole numbers of pixels in 1..{MAX_SIDE}, "
                         f"got {size[0]!r} x {size[1]!r}")
    timing = {k: meta.get(k) for k in ("fps", "seconds")}
    for key, value in timing.items():
        if value is not None and not _positive(value):
            raise InputError(f"{path}: {key} = {value!r} must be a positive number")
    cameras = meta.get("camera_path")
    if not isinstance(cameras, list) or not cameras:
        raise InputError(f"{path} has no camera_path list (or it is empty); expected {NERFSTUDIO}")
    poses, fovs = zip(*(_pose(path, i, c) for i, c in enumerate(cameras)))
    return CameraPath(np.stack(poses), np.array(fovs), int(size[0]), int(size[1]), timing["fps"], timing["seconds"])


def camera_path_cameras(cp: CameraPath, n_frames: int) -> list[Camera]:
    """``n_frames`` Cameras running evenly (by index) through the path's cameras, fov interpolated linearly."""
    knots = np.arange(len(cp.fov_y_deg), dtype=np.float64)
    poses = interpolate_poses(cp.world_from_cam, knots, n_frames)
    t = np.linspace(0.0, knots[-1], n_frames) if n_frames > 1 else knots[:1]
    fovs = np.interp(t, knots, cp.fov_y_deg)
    w, h = cp.width, cp.height
    out = []
    for pose, fov in zip(poses, fovs):
        f = h / 2 / math.tan(math.radians(fov) / 2)
        out.append(Camera(pose, f, f, w / 2, h / 2, w, h))
    return out
