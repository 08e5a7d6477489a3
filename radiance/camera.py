"""The one camera model, and exact conversions to every convention the workflow meets.

Frames, stated once for the whole project:

- camera: OpenCV axes, +x right, +y down, +z forward (what COLMAP writes);
- world: whatever the poses are given in (COLMAP's, a Mitsuba scene's); units are world units;
- COLMAP: ``cam_from_world`` rotation R and translation t, so ``x_cam = R @ x_world + t``;
- LLFF ``poses_bounds.npy``: rows of 17 floats, a 3x5 matrix [R | t | hwf] flattened row-major with
  camera-to-world columns in [down, right, back] order and hwf = [height, width, focal], then near, far;
- NeRF / instant-ngp ``transforms.json``: camera-to-world in OpenGL axes (+x right, +y up, +z back),
  so ``transform_matrix = world_from_cam @ diag(1, -1, -1, 1)``;
- Mitsuba ``perspective`` sensor: +x left, +y up, +z forward, so
  ``to_world = world_from_cam @ diag(-1, -1, 1, 1)``;
- pixels: continuous coordinates (u, v) with u along the width, v down the height; the top-left
  pixel covers [0, 1]^2, so its centre is (0.5, 0.5).

What each convention can express: COLMAP and transforms.json hold every Camera exactly. LLFF stores one
focal and assumes the principal point at the image centre (fx == fy, cx = W/2, cy = H/2). Mitsuba's
perspective sensor has square pixels (fx == fy) but takes an off-centre principal point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

OPENGL_FROM_OPENCV = np.diag([1.0, -1.0, -1.0, 1.0])
MITSUBA_FROM_OPENCV = np.diag([-1.0, -1.0, 1.0, 1.0])
RIGID_TOL = 1e-4


def rigid_problem(m: np.ndarray) -> str | None:
    """Why ``m`` is not a 4x4 rigid transform (rotation + translation), or None when it is."""
    m = np.asarray(m, dtype=np.float64)
    if m.shape != (4, 4):
        return f"pose has shape {m.shape}, expected (4, 4)"
    if not np.all(np.isfinite(m)):
        return "pose contains NaN or inf"
    if np.abs(m[3] - [0, 0, 0, 1]).max() > RIGID_TOL:
        return "pose's last row is not [0, 0, 0, 1]"
    r = m[:3, :3]
    if np.abs(r.T @ r - np.eye(3)).max() > RIGID_TOL or np.linalg.det(r) < 0:
        return "pose's rotation is not orthonormal with determinant +1 (scaled, sheared or mirrored)"
    return None


@dataclass(frozen=True)
class Camera:
    """Pinhole camera, OpenCV axes (+x right, +y down, +z forward).

    world_from_cam: (4, 4) float64 rigid transform, world units.
    fx, fy, cx, cy: pixels; the top-left pixel's centre is (0.5, 0.5).
    width, height: image size in pixels.
    """

    world_from_cam: np.ndarray
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self):
        m = np.array(self.world_from_cam, dtype=np.float64)
        problem = rigid_problem(m)
        if problem:
            raise ValueError(problem)
        m.setflags(write=False)
        object.__setattr__(self, "world_from_cam", m)
        if not (self.fx > 0 and self.fy > 0 and math.isfinite(self.fx) and math.isfinite(self.fy)):
            raise ValueError(f"focal lengths must be positive and finite, got fx={self.fx}, fy={self.fy}")
        if not (math.isfinite(self.cx) and math.isfinite(self.cy)):
            raise ValueError(f"principal point must be finite, got cx={self.cx}, cy={self.cy}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")

    @property
    def cam_from_world(self) -> np.ndarray:
        """(4, 4) float64 world-to-camera transform."""
        r, t = self.world_from_cam[:3, :3], self.world_from_cam[:3, 3]
        out = np.eye(4)
        out[:3, :3] = r.T
        out[:3, 3] = -r.T @ t
        return out

    @property
    def center(self) -> np.ndarray:
        """(3,) camera centre in world units."""
        return self.world_from_cam[:3, 3].copy()

    @property
    def fov(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view in radians, across the whole image."""
        return 2 * math.atan(self.width / (2 * self.fx)), 2 * math.atan(self.height / (2 * self.fy))

    def scaled(self, factor: int) -> Camera:
        """The same camera for its image cropped to multiples of ``factor`` and box-averaged by it.

        The crop drops only right/bottom pixels, so pixel coordinates divide exactly: (u, v) becomes
        (u / factor, v / factor), and the image is width // factor by height // factor pixels.
        """
        w, h = int(self.width // factor), int(self.height // factor)
        return replace(self, fx=self.fx / factor, fy=self.fy / factor, cx=self.cx / factor, cy=self.cy / factor,
                       width=w, height=h)


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) world_from_cam (OpenCV axes) of a camera at ``eye`` looking at ``target``.

    ``up`` is the world direction that appears up in the image (the camera's -y).
    """
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)  # right-handed OpenCV frame: right = forward x up, down = forward x right
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, eye
    return m


# ---------------------------------------------------------------- COLMAP

def from_colmap(r_cam_from_world, t_cam_from_world, fx, fy, cx, cy, width, height) -> Camera:
    """Camera from COLMAP's world-to-camera rotation (3, 3) and translation (3,) and PINHOLE intrinsics."""
    cam_from_world = np.eye(4)
    cam_from_world[:3, :3] = r_cam_from_world
    cam_from_world[:3, 3] = t_cam_from_world
    problem = rigid_problem(cam_from_world)
    if problem:
        raise ValueError(problem)
    r, t = cam_from_world[:3, :3], cam_from_world[:3, 3]
    world_from_cam = np.eye(4)
    world_from_cam[:3, :3] = r.T
    world_from_cam[:3, 3] = -r.T @ t
    return Camera(world_from_cam, float(fx), float(fy), float(cx), float(cy), int(width), int(height))


def to_colmap(cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """COLMAP's (R (3, 3), t (3,)) world-to-camera for ``cam``; intrinsics are the Camera's own fields."""
    m = cam.cam_from_world
    return m[:3, :3].copy(), m[:3, 3].copy()


# ---------------------------------------------------------------- LLFF

def to_llff_row(cam: Camera, near: float, far: float) -> np.ndarray:
    """(17,) float64 LLFF row: [down, right, back | t | (H, W, focal)] flattened row-major, near, far.

    LLFF keeps one focal and a centred principal point; a camera it cannot hold raises ValueError.
    """
    if not (math.isclose(cam.fx, cam.fy, rel_tol=1e-6) and math.isclose(cam.cx, cam.width / 2, abs_tol=1e-6)
            and math.isclose(cam.cy, cam.height / 2, abs_tol=1e-6)):
        raise ValueError("LLFF rows need fx == fy and the principal point at the image centre")
    c2w = cam.world_from_cam
    right, down, forward, t = c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3]
    pose = np.stack([down, right, -forward, t, [cam.height, cam.width, cam.fx]], axis=1)  # (3, 5)
    return np.concatenate([pose.reshape(-1), [near, far]])


def from_llff_rows(rows: np.ndarray) -> tuple[list[Camera], np.ndarray]:
    """Cameras and (N, 2) near/far bounds from LLFF rows (N, 17). Raises ValueError on bad rows."""
    rows = np.asarray(rows, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != 17:
        raise ValueError(f"poses_bounds has shape {rows.shape}, expected (N, 17)")
    cams = []
    for i, row in enumerate(rows):
        if not np.all(np.isfinite(row)):
            raise ValueError(f"row {i} contains NaN or inf")
        pose = row[:15].reshape(3, 5)
        down, right, back, t = pose[:, 0], pose[:, 1], pose[:, 2], pose[:, 3]
        h, w, f = pose[:, 4]
        c2w = np.eye(4)
        c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = right, down, -back, t
        try:
            cams.append(Camera(c2w, f, f, w / 2, h / 2, int(round(w)), int(round(h))))
        except ValueError as exc:
            raise ValueError(f"row {i}: {exc}") from None
    return cams, rows[:, 15:17].copy()


# ---------------------------------------------------------------- NeRF / instant-ngp transforms.json

def to_nerf_matrix(cam: Camera) -> np.ndarray:
    """(4, 4) camera-to-world in OpenGL axes, as transforms.json's ``transform_matrix`` holds it."""
    return cam.world_from_cam @ OPENGL_FROM_OPENCV


def intrinsics_json(cam: Camera) -> dict:
    """transforms.json intrinsics keys for ``cam`` (instant-ngp names, plus NeRF's camera_angle_x)."""
    return {"camera_angle_x": cam.fov[0], "camera_angle_y": cam.fov[1],
            "fl_x": cam.fx, "fl_y": cam.fy, "cx": cam.cx, "cy": cam.cy, "w": cam.width, "h": cam.height}


def to_transforms(cams: list[Camera], file_paths: list[str]) -> dict:
    """transforms.json content: intrinsics at the top when all cameras share them, else per frame."""
    intr = [intrinsics_json(c) for c in cams]
    shared = bool(intr) and all(i == intr[0] for i in intr)
    meta = dict(intr[0]) if shared else {}
    meta["frames"] = []
    for cam, path, i in zip(cams, file_paths, intr):
        frame = {"file_path": path, "transform_matrix": to_nerf_matrix(cam).tolist()}
        if not shared:
            frame.update(i)
        meta["frames"].append(frame)
    return meta


def from_transforms_frame(meta: dict, frame: dict, image_size: tuple[int, int] | None = None) -> Camera:
    """Camera of one transforms.json frame; per-frame intrinsics override the top-level ones.

    image_size: (width, height) of the frame's image, needed when the file gives only camera_angle_x.
    Raises ValueError (or KeyError for a missing key) on bad content.
    """
    get = lambda k: frame.get(k, meta.get(k))  # noqa: E731
    w, h = get("w"), get("h")
    if (w is None or h is None) and image_size is not None:
        w, h = image_size
    if w is None or h is None:
        raise ValueError("no image size: give w and h, or the image itself")
    fx, fy = get("fl_x"), get("fl_y")
    if fx is None:
        angle_x = get("camera_angle_x")
        if angle_x is None:
            raise ValueError("no focal length: give fl_x or camera_angle_x")
        fx = 0.5 * w / math.tan(0.5 * angle_x)
    if fy is None:
        angle_y = get("camera_angle_y")
        fy = 0.5 * h / math.tan(0.5 * angle_y) if angle_y is not None and get("fl_x") is not None else fx
    cx, cy = get("cx"), get("cy")
    cx = w / 2 if cx is None else cx
    cy = h / 2 if cy is None else cy
    m = np.asarray(frame["transform_matrix"], dtype=np.float64)
    if m.shape != (4, 4):
        raise ValueError(f"transform_matrix has shape {m.shape}, expected (4, 4)")
    return Camera(m @ OPENGL_FROM_OPENCV, float(fx), float(fy), float(cx), float(cy), int(w), int(h))


# ---------------------------------------------------------------- Mitsuba

def mitsuba_to_world(cam: Camera) -> np.ndarray:
    """(4, 4) ``to_world`` of a Mitsuba sensor (+x left, +y up, +z forward) for ``cam``."""
    return cam.world_from_cam @ MITSUBA_FROM_OPENCV


def mitsuba_perspective(cam: Camera) -> dict:
    """Plain-number settings of a Mitsuba ``perspective`` sensor for ``cam``.

    Returns fov (degrees, along x), principal_point_offset_x/_y (fractions of the film size) and the
    film width/height. Mitsuba's pixels are square, so fx != fy raises ValueError.
    """
    if not math.isclose(cam.fx, cam.fy, rel_tol=1e-6):
        raise ValueError(f"Mitsuba's perspective sensor has square pixels; fx={cam.fx} != fy={cam.fy}")
    return {"fov_x_deg": math.degrees(cam.fov[0]),
            # Mitsuba shifts the image window, not the principal point: opposite sign (checked by rays).
            "principal_point_offset_x": (cam.width / 2 - cam.cx) / cam.width,
            "principal_point_offset_y": (cam.height / 2 - cam.cy) / cam.height,
            "width": cam.width, "height": cam.height}


# ---------------------------------------------------------------- rays and projection

def pixel_rays(cam: Camera, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-space rays through pixel coordinates (u, v) (arrays of one shape S).

    Returns origins (S + (3,)) at the camera centre and unit directions (S + (3,)), float64.
    """
    d_cam = np.stack([(np.asarray(u) - cam.cx) / cam.fx, (np.asarray(v) - cam.cy) / cam.fy,
                      np.ones(np.shape(u))], axis=-1)
    d = d_cam @ cam.world_from_cam[:3, :3].T
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return np.broadcast_to(cam.center, d.shape).copy(), d


def project(cam: Camera, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel coordinates (u, v) and camera depth z (world units along +z) of world points (N, 3)."""
    p = np.asarray(points, dtype=np.float64) @ cam.cam_from_world[:3, :3].T + cam.cam_from_world[:3, 3]
    z = p[:, 2]
    return cam.fx * p[:, 0] / z + cam.cx, cam.fy * p[:, 1] / z + cam.cy, z


def orbit_basis(up) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, up) unit vectors, right-handed: azimuth 0 of orbit_poses along a, 90 degrees along b."""
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    a = np.cross(up, [1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.cross(up, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    return a, np.cross(up, a), up


def orbit_poses(center, radius: float, elevation_deg: float, n: int, up=(0.0, 0.0, 1.0),
                start_deg: float = 0.0, azimuths_deg=None) -> list[np.ndarray]:
    """``n`` world_from_cam (4, 4) poses evenly on a circle around ``center`` (world z up by default),
    at ``elevation_deg`` above the horizontal plane, each looking at the centre; or with ``azimuths_deg``
    one pose at each of those azimuths (orbit_basis) instead."""
    center = np.asarray(center, dtype=np.float64)
    a, b, up = orbit_basis(up)
    el = math.radians(elevation_deg)
    if azimuths_deg is None:
        azimuths_deg = [start_deg + 360.0 * k / n for k in range(n)]
    poses = []
    for az_deg in azimuths_deg:
        az = math.radians(az_deg)
        eye = center + radius * (math.cos(el) * (math.cos(az) * a + math.sin(az) * b) + math.sin(el) * up)
        poses.append(look_at(eye, center, up))
    return poses
