"""Scene frame (centre, radius, up, forward-facing) and render paths on synthetic rigs with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radiance import camera, frame
from radiance.camera import Camera
from radiance.render import paths

F, W, H = 200.0, 200, 150  # fov_x 53.1 deg, fov_y 41.1 deg: the narrower half-angle is atan(75 / 200)
HALF_FOV = math.atan(H / 2 / F)


def cams_of(poses) -> list[Camera]:
    return [Camera(p, F, F, W / 2, H / 2, W, H) for p in poses]


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def angle_deg(a, b) -> float:
    return math.degrees(math.acos(np.clip(unit(a) @ unit(b), -1, 1)))


def basis(up):
    """Two unit vectors completing ``up`` to a right-handed frame."""
    a = unit(np.cross(up, [1.0, 0.0, 0.0]))
    return a, np.cross(up, a)


CENTER = np.array([1.0, -2.0, 0.5])
UP = unit([0.2, -0.1, 1.0])  # a tilted world: the answer must not lean on world z


def handheld_loop(n=60, radius=4.0, height=1.5, seed=0, arc_deg=360.0) -> list[Camera]:
    """A wobbly hand-held walk around CENTER: radius +-0.3, height +-0.2, aim off by up to 0.15, roll 3 deg."""
    rng = np.random.default_rng(seed)
    a, b = basis(UP)
    poses = []
    for k in range(n):
        t = math.radians(arc_deg) * k / n + rng.normal(0, 0.02)
        r = radius + rng.uniform(-0.3, 0.3)
        eye = CENTER + r * (math.cos(t) * a + math.sin(t) * b) + (height + rng.uniform(-0.2, 0.2)) * UP
        aim = CENTER + rng.uniform(-0.15, 0.15, 3)
        tilt = UP + rng.normal(0, math.radians(3), 3)
        poses.append(camera.look_at(eye, aim, tilt))
    return cams_of(poses)


def ball_points(n, radius, seed=1) -> np.ndarray:
    """(n, 3) points uniform in a ball of ``radius`` around CENTER."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return CENTER + d * radius * rng.random((n, 1)) ** (1 / 3)


def llff_rig(n=20, seed=0, depth=4.0) -> tuple[list[Camera], np.ndarray]:
    """LLFF-like: centres on a 0.6 x 0.4 patch, all looking along +y (jitter 3 deg); near 2, far 10."""
    rng = np.random.default_rng(seed)
    poses = []
    for _ in range(n):
        eye = np.array([rng.uniform(-0.3, 0.3), 0.0, rng.uniform(-0.2, 0.2)])
        look = np.array([0.0, depth, 0.0]) + rng.normal(0, depth * math.radians(3), 3)
        poses.append(camera.look_at(eye, look, [0, 0, 1]))
    bounds = np.column_stack([rng.uniform(2.0, 2.5, n), rng.uniform(8.0, 10.0, n)])
    return cams_of(poses), bounds


# ---------------------------------------------------------------- centre, radius, up

def test_meeting_point_of_exact_axes_is_the_target():
    cams = cams_of(camera.orbit_poses(CENTER, 4.0, 30.0, 12, up=UP))
    point, cond = frame.axes_meeting_point(cams)
    np.testing.assert_allclose(point, CENTER, atol=1e-9)
    assert cond < 10


def test_handheld_loop_recovers_centre_up_and_compact_object_radius():
    cams = handheld_loop()
    f = frame.scene_frame(cams, ball_points(400, 0.8))
    assert not f.forward_facing
    assert np.linalg.norm(f.center - CENTER) < 0.1
    assert angle_deg(f.up, UP) < 2.0
    # points only on the object: their 95th-percentile distance, 0.8 * 0.95^(1/3) = 0.787, sets the radius
    assert f.radius == pytest.approx(0.787, abs=0.04)


def test_room_points_leave_the_view_radius():
    # Walls (far points) push the points' percentile out: the radius is the sphere each camera sees whole.
    cams = handheld_loop()
    rng = np.random.default_rng(2)
    d = rng.normal(size=(300, 3))
    walls = CENTER + d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(8, 12, (300, 1))
    f = frame.scene_frame(cams, np.concatenate([ball_points(400, 0.8), walls]))
    dist = np.median([np.linalg.norm(c.center - f.center) for c in cams])
    assert f.radius == pytest.approx(dist * math.sin(HALF_FOV), rel=1e-9)
    assert 4.0 * math.sin(HALF_FOV) < f.radius < 4.6 * math.sin(HALF_FOV)  # 4..4.6 units away
    assert np.linalg.norm(f.center - CENTER) < 0.1


def test_few_points_never_shrink_the_region_below_a_quarter_of_the_view_radius():
    cams = handheld_loop()
    f = frame.scene_frame(cams, CENTER + np.zeros((5, 3)))
    assert f.radius == pytest.approx(frame.RADIUS_MIN_FRACTION * frame.view_radius(cams, f.center))
    # no points: the photos alone bound the object, which may fill them (NeRF-synthetic)
    dist = np.median([np.linalg.norm(c.center - f.center) for c in cams])
    expected = max(frame.view_radius(cams, f.center), 0.5 * dist)
    assert frame.scene_frame(cams).radius == pytest.approx(expected)


def test_up_is_the_mean_camera_up_even_when_cameras_pitch_down():
    # Every camera looks down 40 degrees at the centre: its own up leans inwards, the mean does not.
    cams = cams_of(camera.orbit_poses(CENTER, 3.0, 40.0, 16, up=UP))
    assert all(angle_deg(-c.world_from_cam[:3, 1], UP) == pytest.approx(40.0) for c in cams)
    assert angle_deg(frame.mean_up(cams), UP) < 1e-6


# ---------------------------------------------------------------- forward-facing or all around

def test_llff_rig_is_forward_facing_and_360_rigs_are_not():
    cams, bounds = llff_rig()
    assert frame.is_forward_facing(cams, bounds)
    assert frame.is_forward_facing(cams)  # without bounds: axes nearly parallel, no close meeting point
    dolly = cams_of([camera.look_at([x, 0, 0], [x, 5, 0]) for x in np.linspace(-3, 3, 10)])
    assert frame.is_forward_facing(dolly, np.full((10, 2), [2.0, 6.0]))  # parallel axes spread wide
    assert not frame.is_forward_facing(handheld_loop())
    assert not frame.is_forward_facing(cams_of(camera.orbit_poses(CENTER, 4.0, 20.0, 24)))
    rng = np.random.default_rng(0)  # hemisphere: random directions above the object
    z, az = rng.uniform(0.17, 0.99, 30), rng.uniform(0, 2 * math.pi, 30)
    dirs = np.stack([np.sqrt(1 - z**2) * np.cos(az), np.sqrt(1 - z**2) * np.sin(az), z], axis=1)
    assert not frame.is_forward_facing(cams_of([camera.look_at(4 * d, [0, 0, 0]) for d in dirs]))


def test_arc_around_an_object_is_inward_facing_a_short_one_forward():
    # A 90-degree arc: axes up to ~45 deg off their mean, inward. A 60-degree arc passes the angle test
    # (~30 deg) but its centres spread (RMS) ~1.2 against a near depth of 3: inward. 15 degrees: forward.
    for arc, expected in ((90.0, False), (60.0, False), (15.0, True)):
        cams = handheld_loop(n=12, arc_deg=arc, seed=3)
        near = np.full((12, 2), [3.0, 5.0])
        assert frame.is_forward_facing(cams, near) is expected, arc


def test_forward_frame_spans_the_frustum_between_near_and_far():
    cams, bounds = llff_rig()
    f = frame.scene_frame(cams, None, bounds)
    assert f.forward_facing and angle_deg(f.up, [0, 0, 1]) < 3
    box = frame.scene_bbox(f, cams, bounds)
    # points straight ahead at the near and far depths are inside; the box does not reach behind the rig
    for depth in (2.2, 9.0):
        assert np.all(box[0] <= [0, depth, 0]) and np.all([0, depth, 0] <= box[1])
    assert box[0][1] > 1.5 and box[1][1] < 11.0
    np.testing.assert_allclose(f.box[0] <= box[0], True)  # the frame's cube holds the frustum box
    np.testing.assert_allclose(box[1] <= f.box[1], True)
    assert frame.scene_frame(cams) is None  # forward-facing without bounds: no depth, no frame


def test_override_replaces_fields_and_limits_the_forward_box():
    cams, bounds = llff_rig()
    f = frame.scene_frame(cams, None, bounds)
    g = frame.override(f, center=[0, 4, 0], radius=1.0)
    assert g.forward_facing and g.radius == 1.0 and np.array_equal(g.up, f.up)
    np.testing.assert_allclose(frame.scene_bbox(g, cams, bounds), [[-1, 3, -1], [1, 5, 1]])
    h = frame.override(f, up=[0, 0, 5])
    np.testing.assert_allclose(h.up, [0, 0, 1])
    with pytest.raises(ValueError):
        frame.override(f, radius=-1)
    with pytest.raises(ValueError):
        frame.override(f, up=[0, 0, 0])
    with pytest.raises(ValueError):
        frame.override(None, radius=1.0)
    assert frame.override(None, center=[1, 2, 3], radius=2.0).radius == 2.0


# ---------------------------------------------------------------- circles and orbits

@pytest.mark.parametrize("arc_deg", [360.0, 180.0])
def test_circle_fit_recovers_a_tilted_circle(arc_deg):
    rng = np.random.default_rng(4)
    centre, normal, radius = np.array([1.0, 2.0, 3.0]), unit([0.3, -0.5, 0.8]), 2.5
    a, b = basis(normal)
    t = np.radians(rng.uniform(0, arc_deg, 40))
    pts = centre + radius * (np.cos(t)[:, None] * a + np.sin(t)[:, None] * b) + rng.normal(0, 0.01, (40, 3))
    got_c, got_n, got_r = paths.fit_circle(pts)
    assert np.linalg.norm(got_c - centre) < 0.03 and got_r == pytest.approx(radius, abs=0.03)
    assert min(angle_deg(got_n, normal), angle_deg(-got_n, normal)) < 1.0
    with pytest.raises(ValueError):
        paths.fit_circle(np.outer(np.arange(5.0), [1, 2, 3]))  # a line


@pytest.mark.parametrize("around_center", [True, False])
def test_orbit_of_a_wobbly_loop_is_smooth_and_looks_at_the_centre(around_center):
    cams = handheld_loop()
    f = frame.scene_frame(cams)
    path = paths.orbit_path(cams, f, 90, around_center=around_center)
    eyes = np.stack([c.center for c in path])
    steps = np.linalg.norm(np.diff(np.vstack([eyes, eyes[:1]]), axis=0), axis=1)
    assert steps.max() < 1.02 * steps.min()  # evenly spaced on one closed circle
    middle, normal, radius = paths.orbit_circle(cams, f, around_center)
    assert radius == pytest.approx(4.0, abs=0.15)  # the walk's mean radius
    assert angle_deg(normal, UP) < 3.0 and np.allclose(np.abs((eyes - middle) @ normal), 0, atol=1e-9)
    for c in path:
        u, v, z = camera.project(c, f.center[None])
        assert u[0] == pytest.approx(W / 2) and v[0] == pytest.approx(H / 2) and z[0] > 0
        assert -c.world_from_cam[:3, 1] @ f.up > 0.8  # the capture's up stays up (pitch ~20 deg)
    if around_center:  # the object stays at one distance
        dist = np.linalg.norm(eyes - f.center, axis=1)
        assert np.ptp(dist) < 1e-9
    assert np.linalg.norm(eyes[0] - cams[0].center) < 0.5  # starts beside photo 0...
    ahead = [np.linalg.norm(eyes[k] - cams[6].center) for k in (9, -9)]
    assert ahead[0] < ahead[1]  # ...and turns the way the photographer walked
    backwards = paths.orbit_path(cams[::-1], f, 90, around_center=around_center)
    gap = [np.linalg.norm(backwards[k].center - cams[-7].center) for k in (9, -9)]
    assert gap[0] < gap[1]


def azimuths_deg(points) -> np.ndarray:
    a, b = basis(UP)
    rel = np.asarray(points) - CENTER
    return np.degrees(np.arctan2(rel @ b, rel @ a))


@pytest.mark.parametrize("kind", ["photo loop", "synth orbit"])
def test_an_arc_capture_sweeps_its_arc_instead_of_circling_behind_the_wall(kind):
    cams = handheld_loop(n=30, arc_deg=90.0)  # azimuths 0..87 deg: a wall stands on the far side
    f = frame.scene_frame(cams)
    path = paths.orbit_path(cams, f, 48) if kind == "photo loop" else paths.orbit_cameras(cams, CENTER, 48)
    walked, swept = azimuths_deg([c.center for c in cams]), azimuths_deg([c.center for c in path])
    assert walked.min() - 2 < swept.min() < walked.min() + 2 and walked.max() - 2 < swept.max() < walked.max() + 2
    assert np.all((swept > walked.min() - 5) & (swept < walked.max() + 5))  # never behind the object
    steps = np.abs(np.diff(np.append(swept, swept[0])))
    assert steps.max() < 8 and np.sum(steps) == pytest.approx(2 * np.ptp(walked), rel=0.05)  # there and back
    full = paths.orbit_path(handheld_loop(), f, 48)  # a walk around, for contrast: all the way round
    assert np.ptp(azimuths_deg([c.center for c in full])) > 340
    assert paths.walked_arc(np.radians(walked)) is not None and paths.walked_arc(np.radians(
        azimuths_deg([c.center for c in handheld_loop()]))) is None


def test_path_intrinsics_resize_and_centre_the_principal_point():
    cam = Camera(np.eye(4), 100.0, 100.0, 60.0, 40.0, 200, 100)
    assert paths.path_intrinsics(cam) == (100.0, 100.0, 200, 100)
    assert paths.path_intrinsics(cam, 50) == (25.0, 25.0, 50, 25)
    path = paths.orbit_path(handheld_loop(), frame.scene_frame(handheld_loop()), 4, size=50)
    assert (path[0].width, path[0].height, path[0].cx, path[0].cy) == (50, 38, 25.0, 19.0)


# ---------------------------------------------------------------- spiral

def test_spiral_faces_forward_and_stays_within_the_rig_and_bounds():
    cams, bounds = llff_rig(n=30)
    path = paths.spiral_path(cams, bounds, 60)
    assert len(path) == 60
    centers = np.stack([c.center for c in cams])
    mean_axis = unit(np.mean([c.world_from_cam[:3, 2] for c in cams], axis=0))
    lo, hi = centers.min(0) - 0.01, centers.max(0) + 0.01  # (the mean pose is tilted by ~0.5 deg)
    for c in path:
        assert angle_deg(c.world_from_cam[:3, 2], mean_axis) < 10  # faces the way the photos did
        assert np.all(c.center >= lo) and np.all(c.center <= hi)  # never leaves the photos' patch
        assert -c.world_from_cam[:3, 1] @ [0, 0, 1] > 0.98
    # every frame looks at one focus point, between the near and far bounds
    rays = [(c.center, c.world_from_cam[:3, 2]) for c in path]
    focus = frame.axes_meeting_point(path)[0]
    assert all(np.linalg.norm(np.cross(focus - o, d)) < 1e-6 for o, d in rays)
    depth = (focus - np.stack([c.center for c in path]).mean(0)) @ mean_axis
    assert bounds[:, 0].min() < depth < bounds[:, 1].max()
    # LLFF's focus depth: 1 / (0.25 / (0.9 near) + 0.75 / (5 far))
    want = 1 / (0.25 / (0.9 * bounds[:, 0].min()) + 0.75 / (5 * bounds[:, 1].max()))
    assert depth == pytest.approx(want, rel=1e-6)
    spread = np.stack([c.center for c in path]) - centers.mean(0)
    assert np.abs(spread[:, 0]).max() > 0.2  # it does move: two turns across the patch


# ---------------------------------------------------------------- normalized device coordinates

def test_ndc_maps_the_near_plane_to_minus_one_and_is_linear_in_disparity():
    cams, bounds = llff_rig()
    space = frame.ndc_space(cams, bounds)
    assert space.near == pytest.approx(0.75 * bounds[:, 0].min())
    assert angle_deg(space.ref_from_world[2, :3], [0, 1, 0]) < 3  # the reference looks along the rig's +y
    axis, origin = space.ref_from_world[2, :3], -space.ref_from_world[:3, :3].T @ space.ref_from_world[:3, 3]
    depths = np.array([space.near, 2.0, 4.0, 9.0, 1e6])
    q = space.to_ndc(origin + depths[:, None] * axis)
    np.testing.assert_allclose(q[:, :2], 0.0, atol=1e-9)  # the reference axis is the NDC z' axis
    np.testing.assert_allclose(q[:, 2], 1.0 - 2.0 * space.near / depths)  # z' = 1 - 2 near / z
    assert q[0, 2] == pytest.approx(-1.0) and q[-1, 2] == pytest.approx(1.0, abs=1e-5)
    rng = np.random.default_rng(0)
    p = origin + rng.uniform(2.0, 10.0, (50, 1)) * axis + rng.uniform(-1, 1, (50, 3))
    np.testing.assert_allclose(space.to_world(space.to_ndc(p)), p, atol=1e-9)


def test_ndc_box_holds_everything_every_camera_sees_from_near_to_far():
    cams, bounds = llff_rig()
    space = frame.ndc_space(cams, bounds)
    box = frame.ndc_box(space, cams)
    assert box[0, 2] == -1.0 and box[1, 2] == 1.0
    assert np.all(box[0, :2] > -1.6) and np.all(box[1, :2] < 1.6)  # photos span about [-1, 1] in x', y'
    rng = np.random.default_rng(1)
    for cam in cams:
        u, v = rng.uniform(0, W, 40), rng.uniform(0, H, 40)
        o, d = camera.pixel_rays(cam, u, v)
        for depth in (space.near * 1.01, 3.0, 9.0, 500.0):
            z = (d @ space.ref_from_world[2, :3])
            start = (o - origin_of(space)) @ space.ref_from_world[2, :3]
            p = o + ((depth - start) / z)[:, None] * d  # the ray where it crosses reference depth ``depth``
            q = space.to_ndc(p)
            assert np.all(q >= box[0] - 1e-6) and np.all(q <= box[1] + 1e-6)


def origin_of(space) -> np.ndarray:
    return -space.ref_from_world[:3, :3].T @ space.ref_from_world[:3, 3]
