"""The scene frame of a capture (object centre, radius, up, forward-facing), the box to model, and the
normalized device coordinates of a forward-facing capture. (Render paths through the frame: render.paths.)

Pure numpy: cameras (camera.Camera, OpenCV axes: +x right, +y down, +z forward) and world points in,
arrays out; world units throughout. The rules, and why:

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

from radiance.camera import pixel_rays

FORWARD_MAX_ANGLE_DEG = 40.0  # a 360 capture's axes span 180 degrees; the synth forward rig's 0
FORWARD_MAX_SPREAD = 0.3  # camera spread / scene depth: synth's forward rig ~0.08, a 60-degree arc ~0.4
POINT_PERCENTILE = 95.0
RADIUS_MIN_FRACTION = 0.25  # a few points on a logo must not shrink the region to nothing
FORWARD_BOUND_PERCENTILES = (5.0, 95.0)  # near / far over the cameras' bounds for the frustum box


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

def centers_and_axes(cameras) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) camera centres and (N, 3) unit optical axes (+z), world."""
    return (np.stack([c.world_from_cam[:3, 3] for c in cameras]),
            np.stack([c.world_from_cam[:3, 2] for c in cameras]))


def axes_meeting_point(cameras) -> tuple[np.ndarray, float]:
    """Least-squares point nearest every optical axis, and the condition number of its 3x3 system.

    Minimises sum_i |(I - a_i a_i^T)(x - c_i)|^2 over x for centres c_i and unit axes a_i. Parallel
    axes (a forward-facing rig) make the system singular: the condition number is then huge (or inf)
    and the point meaningless. Returns ((3,) world point, condition number).
    """
    centers, axes = centers_and_axes(cameras)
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
    centers = centers_and_axes(cameras)[0]
    normal = np.linalg.svd(centers - centers.mean(0))[2][2]
    return normal if normal @ up >= 0 else -normal


def is_forward_facing(cameras, bounds: np.ndarray | None = None) -> bool:
    """Whether all cameras look one way (LLFF-like); the rule is in the module docstring.

    bounds: (N, 2) near/far per camera (world units) or None; the median near is the scene depth.
    """
    centers, axes = centers_and_axes(cameras)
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
    centers = centers_and_axes(cameras)[0]
    dist = float(np.median(np.linalg.norm(centers - np.asarray(center), axis=1)))
    half_fov = np.median([0.5 * min(c.fov) for c in cameras])
    return dist * math.sin(half_fov)


def object_radius(cameras, center, points: np.ndarray | None = None) -> float:
    """Radius (world units) of the object region around ``center``; the rule is in the module docstring.

    points: (P, 3) world points of the sparse model, or None.
    """
    r_view = view_radius(cameras, center)
    if points is None or len(points) == 0:
        # nothing but the photos bounds the object, and it may fill them corner to corner (NeRF-synthetic
        # objects do): the larger of r_view and half the median camera distance
        dist = float(np.median(np.linalg.norm(centers_and_axes(cameras)[0] - np.asarray(center), axis=1)))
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
    centers, axes = centers_and_axes(cameras)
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
