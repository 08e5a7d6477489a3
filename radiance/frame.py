"""The scene frame of a capture (object centre, radius, up, forward-facing) and render paths through it.

Pure numpy: cameras (camera.Camera, OpenCV axes: +x right, +y down, +z forward) and world points in,
arrays and Cameras out; world units throughout. The rules, and why:

- centre: the least-squares point nearest every camera's optical axis. People aim at what they photograph,
  so the axes of an inward-facing capture all pass near the object.
- radius: min(r_points, r_view), clipped to [RADIUS_MIN_FRACTION * r_view, r_view]. r_view is the median
  camera distance to the centre times sin(half the narrower field of view): the sphere that a camera at
  that distance, aimed at the centre, sees whole, i.e. the region every photo constrains. r_points is the
  95th percentile of the sparse points' distances to the centre (robust to SfM's stray points): it only
  shrinks the region when the reconstructed points are compact (an object on a plain backdrop); when the
  photos show a room its walls put the percentile far out and r_view decides. Without sparse points
  (a transforms.json dataset) the radius is max(r_view, half the median camera distance).
- up: the normalised mean of the cameras' up vectors (-y in OpenCV axes). A camera pitched down at the
  object tilts its up vector inwards; walking all around, those tilts cancel.
- forward-facing (LLFF-like): every optical axis within FORWARD_MAX_ANGLE_DEG of their mean, and either
  the axes do not meet in front of the cameras (parallel or diverging) or the centres spread (RMS distance
  to their centroid) at most FORWARD_MAX_SPREAD times the scene depth (the median near bound; else the
  distance to where the axes meet). A short arc around an object passes the angle test but its cameras
  move a lot for how close the object is: it stays inward-facing. A
  forward-facing frame's centre and radius are those of its frustum box (frustum_box: every camera's view
  between the near and far bounds), and that box, not the cube, is the region to model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from radiance.camera import Camera, look_at, pixel_rays

FORWARD_MAX_ANGLE_DEG = 40.0  # a 360 capture's axes span 180 degrees; the synth forward rig's 0
FORWARD_MAX_SPREAD = 0.3  # camera spread / scene depth: synth's forward rig ~0.08, a 60-degree arc ~0.4
POINT_PERCENTILE = 95.0
RADIUS_MIN_FRACTION = 0.25  # a few points on a logo must not shrink the region to nothing
FORWARD_BOUND_PERCENTILES = (5.0, 95.0)  # near / far over the cameras' bounds for the frustum box
SPIRAL_TURNS, SPIRAL_Z_RATE, SPIRAL_FOCUS_DT = 2, 0.5, 0.75  # LLFF render_path_spiral's defaults


@dataclass(frozen=True)
class SceneFrame:
    """Where the object is: center (3,) float64 world point, radius (world units) of the object region
    (centre +- radius), up (3,) unit world vector, forward_facing: all cameras look one way (LLFF-like)."""

    center: np.ndarray
    radius: float
    up: np.ndarray
    forward_facing: bool

    def __post_init__(self):
        c, u = np.array(self.center, np.float64).reshape(3), np.array(self.up, np.float64).reshape(3)
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(u)) and math.isfinite(self.radius)):
            raise ValueError("scene frame needs a finite centre, radius and up")
        if self.radius <= 0 or np.linalg.norm(u) < 1e-9:
            raise ValueError(f"scene frame needs radius > 0 and a non-zero up, got {self.radius}, {u}")
        for name, v in (("center", c), ("up", u / np.linalg.norm(u))):
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def box(self) -> np.ndarray:
        """(2, 3) float64 [min, max] world cube centre +- radius."""
        return np.stack([self.center - self.radius, self.center + self.radius])


# ---------------------------------------------------------------- the frame

def _centers_axes(cameras) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) camera centres and (N, 3) unit optical axes (+z), world."""
    return (np.stack([c.world_from_cam[:3, 3] for c in cameras]),
            np.stack([c.world_from_cam[:3, 2] for c in cameras]))


def axes_meeting_point(cameras) -> tuple[np.ndarray, float]:
    """Least-squares point nearest every optical axis, and the condition number of its 3x3 system.

    Minimises sum_i |(I - a_i a_i^T)(x - c_i)|^2 over x for centres c_i and unit axes a_i. Parallel
    axes (a forward-facing rig) make the system singular: the condition number is then huge (or inf)
    and the point meaningless. Returns ((3,) world point, condition number).
    """
    centers, axes = _centers_axes(cameras)
    proj = np.eye(3)[None] - axes[:, :, None] * axes[:, None, :]
    lhs = proj.sum(0)
    cond = float(np.linalg.cond(lhs))
    if not math.isfinite(cond) or cond > 1e12:
        return centers.mean(0), math.inf
    return np.linalg.solve(lhs, np.einsum("nij,nj->i", proj, centers)), cond


def mean_up(cameras) -> np.ndarray:
    """(3,) unit world vector: the normalised mean of the cameras' up vectors (-y, OpenCV axes).

    When the up vectors cancel (cameras rolled every which way) the normal of the best plane through the
    camera centres is used instead, turned towards the mean.
    """
    ups = -np.stack([c.world_from_cam[:3, 1] for c in cameras])
    up = ups.mean(0)
    if np.linalg.norm(up) > 1e-3:
        return up / np.linalg.norm(up)
    centers = _centers_axes(cameras)[0]
    normal = np.linalg.svd(centers - centers.mean(0))[2][2]
    return normal if normal @ up >= 0 else -normal


def is_forward_facing(cameras, bounds: np.ndarray | None = None) -> bool:
    """Whether all cameras look one way (LLFF-like); the rule is in the module docstring.

    bounds: (N, 2) near/far per camera (world units) or None; the median near is the scene depth.
    """
    centers, axes = _centers_axes(cameras)
    mean_axis = axes.mean(0)
    if len(cameras) < 2:
        return True  # one view looks one way
    if np.linalg.norm(mean_axis) < 1e-6:
        return False  # axes cancel: all around
    mean_axis /= np.linalg.norm(mean_axis)
    if np.degrees(np.arccos(np.clip(axes @ mean_axis, -1, 1))).max() > FORWARD_MAX_ANGLE_DEG:
        return False
    point, cond = axes_meeting_point(cameras)
    if cond > 1e4 or (point - centers.mean(0)) @ mean_axis <= 0:
        return True  # parallel (cond ~ 1 / angular spread^2) or diverging axes: nothing to circle
    spread = float(np.sqrt(np.mean(np.sum((centers - centers.mean(0)) ** 2, axis=1))))
    depth = float(np.median(np.asarray(bounds)[:, 0])) if bounds is not None else float(
        np.linalg.norm(point - centers.mean(0)))
    return spread <= FORWARD_MAX_SPREAD * depth


def view_radius(cameras, center) -> float:
    """r_view: median camera distance to ``center`` x sin(half the narrower field of view) (world units)."""
    centers = _centers_axes(cameras)[0]
    dist = float(np.median(np.linalg.norm(centers - np.asarray(center), axis=1)))
    half_fov = np.median([min(math.atan(c.width / (2 * c.fx)), math.atan(c.height / (2 * c.fy))) for c in cameras])
    return dist * math.sin(half_fov)


def object_radius(cameras, center, points: np.ndarray | None = None) -> float:
    """Radius (world units) of the object region around ``center``; the rule is in the module docstring.

    points: (P, 3) world points of the sparse model, or None.
    """
    r_view = view_radius(cameras, center)
    if points is None or len(points) == 0:
        # nothing but the photos bounds the object, and it may fill them corner to corner (NeRF-synthetic
        # objects do): the larger of r_view and half the median camera distance
        dist = float(np.median(np.linalg.norm(_centers_axes(cameras)[0] - np.asarray(center), axis=1)))
        return max(r_view, 0.5 * dist)
    r_points = float(np.percentile(np.linalg.norm(np.asarray(points) - np.asarray(center), axis=1),
                                   POINT_PERCENTILE))
    return float(np.clip(r_points, RADIUS_MIN_FRACTION * r_view, r_view))


def frustum_box(cameras, bounds: np.ndarray) -> np.ndarray:
    """(2, 3) world [min, max] box around every camera's view between the near and far depths.

    near / far: the 5th percentile of the cameras' near bounds and the 95th of their far bounds ((N, 2),
    world units along each camera's +z); the box holds the 8 corners of each camera's frustum slice.
    """
    near = float(np.percentile(bounds[:, 0], FORWARD_BOUND_PERCENTILES[0]))
    far = float(np.percentile(bounds[:, 1], FORWARD_BOUND_PERCENTILES[1]))
    corners = []
    for cam in cameras:
        u = np.array([0.0, cam.width, 0.0, cam.width])
        v = np.array([0.0, 0.0, cam.height, cam.height])
        d_cam = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones(4)], axis=1)  # z = 1
        for z in (near, far):
            corners.append((z * d_cam) @ cam.world_from_cam[:3, :3].T + cam.world_from_cam[:3, 3])
    corners = np.concatenate(corners)
    return np.stack([corners.min(0), corners.max(0)])


def scene_frame(cameras, points: np.ndarray | None = None, bounds: np.ndarray | None = None) -> SceneFrame | None:
    """The frame of a capture (rules in the module docstring).

    cameras: (N,) Camera; points: (P, 3) sparse world points or None; bounds: (N, 2) near/far or None.
    A forward-facing capture's centre and radius are those of its frustum box (the cube centre +- radius
    holds it); without bounds its depth is unknown and None is returned.
    """
    up = mean_up(cameras)
    if is_forward_facing(cameras, bounds):
        if bounds is None:
            return None
        box = frustum_box(cameras, np.asarray(bounds, np.float64))
        return SceneFrame(box.mean(0), float((box[1] - box[0]).max()) / 2, up, True)
    center, _ = axes_meeting_point(cameras)
    return SceneFrame(center, object_radius(cameras, center, points), up, False)


def override(frame: SceneFrame | None, center=None, radius=None, up=None) -> SceneFrame:
    """``frame`` with the given fields replaced (None keeps the frame's); without a frame both centre and
    radius must be given (up defaults to world +z; not forward-facing). ValueError on invalid values."""
    if frame is None and (center is None or radius is None):
        raise ValueError("no frame could be found for this capture, so both centre and radius must be given")
    return SceneFrame(frame.center if center is None else np.asarray(center, np.float64),
                      frame.radius if radius is None else float(radius),
                      (frame.up if frame is not None else np.array([0.0, 0.0, 1.0])) if up is None else up,
                      False if frame is None else frame.forward_facing)


def scene_bbox(frame: SceneFrame, cameras, bounds: np.ndarray | None) -> np.ndarray:
    """(2, 3) world box to model: centre +- radius; for a forward-facing frame with bounds, the frustum box
    clipped to that cube (the whole frustum box for a frame found by scene_frame; an overridden centre or
    radius limits it), or the cube itself when the two do not overlap."""
    cube = frame.box
    if not frame.forward_facing or bounds is None:
        return cube
    box = frustum_box(cameras, np.asarray(bounds, np.float64))
    clipped = np.stack([np.maximum(box[0], cube[0]), np.minimum(box[1], cube[1])])
    return clipped if np.all(clipped[1] > clipped[0]) else cube


def resolve(cameras, points=None, bounds=None, known_box=None, center=None, radius=None,
            up=None) -> tuple[SceneFrame | None, np.ndarray | None]:
    """(frame, (2, 3) world box to model) of a dataset, with the user's overrides applied.

    known_box: (2, 3) exact box of a synthetic scene, or None; it sets the frame's centre and radius (half
    its longest side) and stays the box. center (3,), radius, up (3,): overrides (None keeps the found
    value); an overridden centre or radius makes the box scene_bbox of the new frame. (None, known_box) when
    no frame can be found (forward-facing without bounds) and none is given. ValueError on a bad override.
    """
    found = scene_frame(cameras, points, bounds)
    if known_box is not None:
        known_box = np.asarray(known_box, np.float64)
        found = override(found, known_box.mean(0), float((known_box[1] - known_box[0]).max()) / 2)
    if center is None and radius is None and up is None:
        chosen = found
    else:
        chosen = override(found, center, radius, up)
    if chosen is None:
        return None, known_box
    if known_box is not None and center is None and radius is None:
        return chosen, known_box
    return chosen, scene_bbox(chosen, cameras, bounds)


def describe(f: SceneFrame | None) -> str:
    """One line: the frame's centre, radius, up and kind."""
    if f is None:
        return "unknown (forward-facing without near/far bounds); give --center and --radius"
    vec = lambda v: "[" + ", ".join(f"{x:.3g}" for x in v) + "]"  # noqa: E731
    kind = "forward-facing (spiral path)" if f.forward_facing else "inward-facing (orbit path)"
    return f"centre {vec(f.center)}, radius {f.radius:.3g}, up {vec(f.up)}, {kind}"


# ---------------------------------------------------------------- render paths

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
    centers = _centers_axes(cameras)[0]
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

    Frame 0 sits at the first photo's angle and the path turns the way the photographer walked;
    ``frame.up`` is up in every image. Intrinsics: path_intrinsics(cameras[0], size). Raises ValueError
    when the centres do not define a plane.
    """
    centers = _centers_axes(cameras)[0]
    middle, normal, radius = orbit_circle(cameras, frame, around_center)
    e1 = centers[0] - middle
    e1 -= (e1 @ normal) * normal
    if np.linalg.norm(e1) < 1e-9 * radius:
        e1 = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    rel = centers - middle
    turn = np.sum(np.diff(np.unwrap(np.arctan2(rel @ e2, rel @ e1))))  # signed angle walked, radians
    sign = 1.0 if turn >= 0 else -1.0
    fx, fy, w, h = path_intrinsics(cameras[0], size)
    out = []
    for k in range(n_frames):
        theta = sign * 2 * math.pi * k / n_frames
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
    centers, axes = _centers_axes(cameras)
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


# ---------------------------------------------------------------- normalized device coordinates

NDC_NEAR_FRACTION = 0.75  # the NDC near plane at 0.75 x the smallest near bound (LLFF's bd_factor)


@dataclass(frozen=True)
class NdcSpace:
    """Normalized device coordinates of a forward-facing capture (as NeRF does for LLFF scenes).

    ref_from_world: (4, 4) rigid transform to the reference camera (the mean pose, OpenCV axes);
    near: its near plane (world units along its +z); scale: (2 fx / W, 2 fy / H) of the photos.
    A point (x, y, z) of the reference frame, z >= near, maps to (sx x / z, sy y / z, 1 - 2 near / z):
    the near plane goes to z' = -1, infinity to z' = 1, and z' is linear in disparity 1 / z, so a grid
    uniform in NDC samples near things finely and far things coarsely. Lines stay lines.
    """

    ref_from_world: np.ndarray
    near: float
    scale: tuple[float, float]

    def to_ndc(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) world points (in front of the near plane) -> (N, 3) NDC points."""
        p = np.asarray(points, np.float64) @ self.ref_from_world[:3, :3].T + self.ref_from_world[:3, 3]
        z = p[:, 2]
        return np.stack([self.scale[0] * p[:, 0] / z, self.scale[1] * p[:, 1] / z, 1.0 - 2.0 * self.near / z], 1)

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) NDC points with z' < 1 -> (N, 3) world points (inverse of to_ndc)."""
        q = np.asarray(points, np.float64)
        z = 2.0 * self.near / (1.0 - q[:, 2])
        p = np.stack([q[:, 0] * z / self.scale[0], q[:, 1] * z / self.scale[1], z], 1)
        r, t = self.ref_from_world[:3, :3], self.ref_from_world[:3, 3]
        return (p - t) @ r


def ndc_space(cameras, bounds: np.ndarray) -> NdcSpace:
    """The NdcSpace of a forward-facing capture: the reference camera at the mean centre, looking along the
    mean optical axis with the mean down vector orthogonalised against it; near NDC_NEAR_FRACTION x the
    smallest near bound; scale from the median intrinsics. bounds: (N, 2) near/far, world units."""
    centers, axes = _centers_axes(cameras)
    z = axes.mean(0) / np.linalg.norm(axes.mean(0))
    y = np.stack([c.world_from_cam[:3, 1] for c in cameras]).mean(0)
    y -= (y @ z) * z
    y /= np.linalg.norm(y)
    rot = np.stack([np.cross(y, z), y, z])  # rows: the reference camera's x (right), y (down), z (forward)
    ref = np.eye(4)
    ref[:3, :3], ref[:3, 3] = rot, -rot @ centers.mean(0)
    near = NDC_NEAR_FRACTION * float(np.min(np.asarray(bounds)[:, 0]))
    scale = (float(np.median([2 * c.fx / c.width for c in cameras])),
             float(np.median([2 * c.fy / c.height for c in cameras])))
    return NdcSpace(ref, near, scale)


def ndc_box(space: NdcSpace, cameras) -> np.ndarray:
    """(2, 3) NDC [min, max] box that every camera's view crosses between the near plane and infinity:
    x', y' span the image corners' rays where they cross the near plane (z' = -1) and at infinity (their
    slopes); z' spans [-1, 1]."""
    corners = []
    rot = space.ref_from_world[:3, :3]
    for cam in cameras:
        _, d = pixel_rays(cam, np.array([0.0, cam.width, 0.0, cam.width]), np.array([0.0, 0.0, cam.height, cam.height]))
        o = rot @ cam.center + space.ref_from_world[:3, 3]
        d_ref = d @ rot.T
        slope = d_ref[:, :2] / d_ref[:, 2:3]
        at_near = o[:2] + (space.near - o[2]) * slope
        corners += [at_near / space.near * space.scale, slope * space.scale]
    xy = np.concatenate(corners)
    return np.array([[*xy.min(0), -1.0], [*xy.max(0), 1.0]])
