"""Render paths: the Cameras a render moves along, through a capture's scene frame (radiance.frame).

Pure numpy: cameras (camera.Camera, OpenCV axes: +x right, +y down, +z forward) in, Cameras out; world
units throughout. The kinds of path (``path_cameras``'s ``path``): an orbit around the object (around a
synthetic scene's box centre, or along the circle that a real capture's photographer walked; photos taken
along an arc in front of a wall give a sweep along that arc and back, never a circle behind the wall); for a
forward-facing capture an LLFF-style spiral through the photos' positions; ``cameras``, a smooth path
through the photos' own cameras in capture order (radiance.render.interpolate); and a nerfstudio
camera_path.json file (radiance.render.camera_path). Every path camera but a camera_path.json's has the
first photo's focal lengths (scaled to the requested width) and a centred principal point.
"""

from __future__ import annotations

import math

import numpy as np

from radiance.camera import Camera, look_at, orbit_basis, orbit_poses
from radiance.errors import InputError
from radiance.frame import SceneFrame, centers_and_axes, mean_up
from radiance.render.camera_path import camera_path_cameras, read_camera_path
from radiance.render.interpolate import interpolate_poses, motion_knots

SPIRAL_TURNS, SPIRAL_Z_RATE, SPIRAL_FOCUS_DT = 2, 0.5, 0.75  # LLFF render_path_spiral's defaults
PATH_KINDS = ("auto", "orbit", "spiral", "cameras")  # or a camera_path.json file
VIDEO_FPS = 24  # frames per second of every path's GIF and MP4 but a camera_path.json that gives its own
ARC_GAP_DEG = 90.0  # cameras that leave a wider gap around the object took an arc: the orbit sweeps it


def is_path_file(path: str) -> bool:
    """Whether a render ``path`` names a camera_path.json file (anything but PATH_KINDS ending in .json)."""
    return path not in PATH_KINDS and str(path).lower().endswith(".json")


def path_frames(path: str, frames: int | None) -> int | None:
    """Frames a render of ``path`` makes: ``frames`` when given, else a camera_path.json's own
    (radiance.render.camera_path.CameraPath.frames), else None (the run's default). InputError for a bad
    file."""
    if frames is not None or not is_path_file(path):
        return frames
    return read_camera_path(path).frames


def path_fps(path: str) -> float:
    """Frames per second of ``path``'s video: a camera_path.json's fps, else VIDEO_FPS."""
    fps = read_camera_path(path).fps if is_path_file(path) else None
    return VIDEO_FPS if fps is None else fps


def fit_plane(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares plane through (N, 3) points by SVD: (mean (3,), in-plane unit axes (2, 3), unit normal
    (3,) of arbitrary sign). ValueError for fewer than 3 points or points on a line."""
    points = np.asarray(points, np.float64)
    if len(points) < 3:
        raise ValueError(f"a plane needs at least 3 points, got {len(points)}")
    mean = points.mean(0)
    _, s, vt = np.linalg.svd(points - mean)
    if s[1] < 1e-9 * max(s[0], 1e-300):
        raise ValueError("the points lie on a line: no plane")
    return mean, vt[:2], vt[2]


def fit_circle(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Best circle through (N, 3) points: fit_plane, then an algebraic (Kasa) circle fit in the plane.

    Solves x^2 + y^2 = 2 a x + 2 b y + c in least squares over the in-plane coordinates (x, y).
    Returns (centre (3,), unit plane normal (3,) of arbitrary sign, radius); ValueError as fit_plane.
    """
    mean, axes, normal = fit_plane(points)
    xy = (np.asarray(points, np.float64) - mean) @ axes.T
    lhs = np.column_stack([2 * xy, np.ones(len(xy))])
    (a, b, c), *_ = np.linalg.lstsq(lhs, (xy ** 2).sum(1), rcond=None)
    return mean + a * axes[0] + b * axes[1], normal, float(math.sqrt(max(c + a * a + b * b, 0.0)))


def walked_arc(angles) -> tuple[float, float] | None:
    """(start, span) in radians of the arc that cameras at ``angles`` (radians, around the object) cover,
    when they leave a gap wider than ARC_GAP_DEG (an arc in front of a wall, not a walk around); else None.
    The arc runs counter-clockwise from start to start + span."""
    a = np.sort(np.mod(np.asarray(angles, np.float64), 2 * math.pi))
    gaps = np.diff(np.append(a, a[0] + 2 * math.pi))
    widest = int(np.argmax(gaps))
    if gaps[widest] <= math.radians(ARC_GAP_DEG):
        return None
    return float(a[(widest + 1) % len(a)]), float(2 * math.pi - gaps[widest])


def arc_sweep(arc: tuple[float, float], n_frames: int) -> np.ndarray:
    """(n_frames,) angles from one end of ``arc`` (walked_arc's) to the other and back, slowing at each end."""
    start, span = arc
    k = np.arange(n_frames)
    return start + span * 0.5 * (1 - np.cos(2 * math.pi * k / n_frames))


def path_intrinsics(cam: Camera, size: int = 0) -> tuple[float, float, int, int]:
    """(fx, fy, width, height) of render-path cameras: ``cam``'s, resized to ``size`` pixels wide when size > 0
    (principal points are centred)."""
    scale = size / cam.width if size > 0 else 1.0
    return cam.fx * scale, cam.fy * scale, round(cam.width * scale), round(cam.height * scale)


def orbit_circle(cameras, frame: SceneFrame, around_center: bool = True) -> tuple[np.ndarray, np.ndarray, float]:
    """(centre (3,), unit normal (3,) towards frame.up, radius) of the orbit through the camera centres.

    The plane is fit_plane's through the centres (a hand-held loop's tilt is kept). around_center: the
    circle's centre is frame.center projected into that plane and its radius the centres' mean in-plane
    distance from it (the least-squares radius for a fixed centre), so the object stays at one distance
    and turns at an even rate even when the walk was lopsided; else the free fit_circle.
    """
    centers = centers_and_axes(cameras)[0]
    if around_center:
        mean, _, normal = fit_plane(centers)
        middle = frame.center + ((mean - frame.center) @ normal) * normal
        rel = centers - middle
        radius = float(np.mean(np.linalg.norm(rel - np.outer(rel @ normal, normal), axis=1)))
    else:
        middle, normal, radius = fit_circle(centers)
    if radius <= 0:
        raise ValueError("the camera centres do not go around the object: no orbit")
    return middle, (normal if normal @ frame.up >= 0 else -normal), radius


def orbit_path(cameras, frame: SceneFrame, n_frames: int, size: int = 0, around_center: bool = True) -> list[Camera]:
    """``n_frames`` Cameras evenly on orbit_circle(cameras, frame, around_center), each looking at frame.center.

    Frame 0 sits at the first photo's angle and the path turns the way the photographer walked; photos
    taken along an arc (walked_arc) give a path that sweeps the arc and back instead of circling behind
    what they faced. ``frame.up`` is up in every image. Intrinsics: path_intrinsics(cameras[0], size).
    Raises ValueError when the centres do not define a plane.
    """
    centers = centers_and_axes(cameras)[0]
    middle, normal, radius = orbit_circle(cameras, frame, around_center)
    e1 = centers[0] - middle
    e1 -= (e1 @ normal) * normal
    if np.linalg.norm(e1) < 1e-9 * radius:
        e1 = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    rel = centers - middle
    angles = np.arctan2(rel @ e2, rel @ e1)
    turn = np.sum(np.diff(np.unwrap(angles)))  # signed angle walked, radians
    sign = 1.0 if turn >= 0 else -1.0
    arc = walked_arc(angles)
    thetas = arc_sweep(arc, n_frames) if arc else sign * 2 * math.pi * np.arange(n_frames) / n_frames
    fx, fy, w, h = path_intrinsics(cameras[0], size)
    out = []
    for theta in thetas:
        eye = middle + radius * (math.cos(theta) * e1 + math.sin(theta) * e2)
        out.append(Camera(look_at(eye, frame.center, frame.up), fx, fy, w / 2, h / 2, w, h))
    return out


def spiral_path(cameras, bounds: np.ndarray, n_frames: int, size: int = 0, up=None) -> list[Camera]:
    """``n_frames`` Cameras on an LLFF-style spiral through the photos' positions, for a forward-facing capture.

    The mean pose looks along the mean optical axis, with ``up`` (default mean_up) orthogonalised against it.
    In that frame the centres' offsets span [P10, P90] per axis (right, up, forward); the spiral runs round
    the middle of that range, (r_right cos t, r_up sin t, r_fwd sin(t / 2)) with the radii its half-widths,
    for t over SPIRAL_TURNS turns, so it never leaves where the photos were taken (LLFF centres it on the
    mean pose with 90th-percentile radii, which overshoots a lopsided patch). Every frame looks at the
    focus point ahead on the mean axis at depth 1 / ((1 - dt) / near + dt / far), dt 0.75, near 0.9 x the
    smallest near bound, far 5 x the largest far bound: LLFF's choice, a depth weighted towards far in
    disparity, which keeps parallax gentle. bounds: (N, 2) near/far, world units.
    """
    centers, axes = centers_and_axes(cameras)
    forward = axes.mean(0)
    forward /= np.linalg.norm(forward)
    up = mean_up(cameras) if up is None else np.asarray(up, np.float64)
    up = up - (up @ forward) * forward
    up /= np.linalg.norm(up)
    right = np.cross(forward, up)  # OpenCV: right = forward x up (see camera.look_at)
    rot = np.stack([right, up, forward])  # world -> (right, up, forward)
    lo, hi = np.percentile((centers - centers.mean(0)) @ rot.T, [10, 90], axis=0)
    origin = centers.mean(0) + 0.5 * (lo + hi) @ rot
    radii = 0.5 * (hi - lo)
    bounds = np.asarray(bounds, np.float64)
    near, far = 0.9 * float(bounds[:, 0].min()), 5.0 * float(bounds[:, 1].max())
    focus = origin + forward / ((1 - SPIRAL_FOCUS_DT) / near + SPIRAL_FOCUS_DT / far)
    fx, fy, w, h = path_intrinsics(cameras[0], size)
    out = []
    for t in np.linspace(0.0, 2 * math.pi * SPIRAL_TURNS, n_frames, endpoint=False):
        offset = radii * np.array([math.cos(t), math.sin(t), math.sin(SPIRAL_Z_RATE * t)])
        eye = origin + offset @ rot
        out.append(Camera(look_at(eye, focus, up), fx, fy, w / 2, h / 2, w, h))
    return out


def orbit_cameras(cameras, center, n_frames: int, size: int = 0) -> list[Camera]:
    """Cameras on a circle around ``center`` at the input cameras' mean elevation and distance, or where
    the cameras cover only an arc of it (walked_arc), sweeping that arc and back.

    "Up" is mean_up(cameras); intrinsics are path_intrinsics(cameras[0], size). Returns n_frames Cameras,
    looking at the centre.
    """
    center = np.asarray(center, dtype=np.float64)
    up = mean_up(cameras)
    offsets = centers_and_axes(cameras)[0] - center
    dist = np.linalg.norm(offsets, axis=1)
    elevation = float(np.degrees(np.mean(np.arcsin(np.clip(offsets @ up / dist, -1, 1)))))
    a, b, _ = orbit_basis(up)
    arc = walked_arc(np.arctan2(offsets @ b, offsets @ a))
    azimuths = None if arc is None else np.degrees(arc_sweep(arc, n_frames))
    fx, fy, w, h = path_intrinsics(cameras[0], size)
    return [Camera(pose, fx, fy, w / 2, h / 2, w, h)
            for pose in orbit_poses(center, float(dist.mean()), elevation, n_frames, up=up, azimuths_deg=azimuths)]


def capture_order(dataset) -> list[Camera]:
    """The dataset's cameras in capture order: sorted by image name where the dataset has names (a
    radiance.train.scene.Scene has none: its cameras are already in the dataset's order, which every format
    but NeRF-synthetic's train + test files sorts by name)."""
    names = getattr(dataset, "names", None)
    order = range(len(dataset.cameras)) if names is None else sorted(range(len(names)), key=lambda i: names[i])
    return [dataset.cameras[i] for i in order]


def camera_walk(cameras, n_frames: int, size: int = 0) -> list[Camera]:
    """``n_frames`` Cameras along a smooth path through every camera of ``cameras``, in their order: from the
    first to the last, spaced evenly in distance moved plus angle turned (interpolate.motion_knots), so a
    pause to turn on the spot does not freeze the video. Intrinsics: path_intrinsics(cameras[0], size)."""
    poses = np.stack([c.world_from_cam for c in cameras])
    fx, fy, w, h = path_intrinsics(cameras[0], size)
    return [Camera(p, fx, fy, w / 2, h / 2, w, h) for p in interpolate_poses(poses, motion_knots(poses), n_frames)]


def path_cameras(dataset, path: str, center, n_frames: int, size: int = 0) -> list[Camera]:
    """A render's n_frames Cameras along ``path``: 'orbit', 'spiral', 'auto' (spiral for a forward-facing
    frame, else orbit), 'cameras' (camera_walk through capture_order(dataset)) or a camera_path.json file
    (its own cameras and size: radiance.render.camera_path).

    A synth scene orbits ``center`` (the box centre) as orbit_cameras does; a real capture circles its photos'
    loop (orbit_path), or ``center`` when its centres lie on a line. The spiral (spiral_path) needs near/far
    bounds. dataset: a data.dataset.Dataset or train.scene.Scene; size: width in pixels (0 = the photos').
    InputError for a spiral without bounds or a bad camera_path.json.
    """
    if is_path_file(path):
        return camera_path_cameras(read_camera_path(path), n_frames)
    if path == "cameras":
        return camera_walk(capture_order(dataset), n_frames, size)
    f = dataset.frame
    if path == "auto":
        path = "spiral" if f is not None and f.forward_facing else "orbit"
    if path == "spiral":
        if dataset.bounds is None:
            raise InputError(f"{dataset.root}: --path spiral needs near/far bounds (poses_bounds.npy or a COLMAP "
                             "model); use --path orbit")
        return spiral_path(dataset.cameras, dataset.bounds, n_frames, size, up=None if f is None else f.up)
    if dataset.format != "synth" and f is not None:
        try:
            return orbit_path(dataset.cameras, f, n_frames, size)
        except ValueError:  # centres on a line: no plane to circle in
            center = f.center
    return orbit_cameras(dataset.cameras, center, n_frames, size)
