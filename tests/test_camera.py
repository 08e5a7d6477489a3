"""Camera conventions: exact round trips between every pair, projection, and refusals (no rendering)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from radiance import camera
from radiance.camera import Camera


def random_pose(rng: np.random.Generator) -> np.ndarray:
    """(4, 4) random rigid world_from_cam: uniform-ish rotation (QR of a Gaussian), translation in [-5, 5]^3."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = q, rng.uniform(-5, 5, 3)
    return m


def random_cameras(n: int, centred: bool, seed: int = 0) -> list[Camera]:
    """n cameras with random poses, fx == fy; principal point centred or off-centre by a few pixels."""
    rng = np.random.default_rng(seed)
    cams = []
    for _ in range(n):
        w, h = int(rng.integers(20, 800)), int(rng.integers(20, 800))
        f = float(rng.uniform(0.5, 2.0) * w)
        dx, dy = (0.0, 0.0) if centred else rng.uniform(-10, 10, 2)
        cams.append(Camera(random_pose(rng), f, f, w / 2 + dx, h / 2 + dy, w, h))
    return cams


# ---------------------------------------------------------------- one (to, from) pair per convention

def via_colmap(cam: Camera) -> Camera:
    r, t = camera.to_colmap(cam)
    return camera.from_colmap(r, t, cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height)


def via_llff(cam: Camera) -> Camera:
    cams, bounds = camera.from_llff_rows(camera.to_llff_row(cam, 0.5, 7.0)[None])
    assert bounds.tolist() == [[0.5, 7.0]]
    return cams[0]


def via_transforms(cam: Camera) -> Camera:
    meta = camera.to_transforms([cam], ["images/a.png"])
    return camera.from_transforms_frame(meta, meta["frames"][0])


def via_mitsuba(cam: Camera) -> Camera:
    """Back from a Mitsuba sensor's to_world and settings (the inverse of mitsuba_perspective)."""
    s = camera.mitsuba_perspective(cam)
    w, h = s["width"], s["height"]
    f = 0.5 * w / math.tan(math.radians(s["fov_x_deg"]) / 2)
    cx, cy = w / 2 - s["principal_point_offset_x"] * w, h / 2 - s["principal_point_offset_y"] * h
    return Camera(camera.mitsuba_to_world(cam) @ camera.MITSUBA_FROM_OPENCV, f, f, cx, cy, w, h)


CONVERSIONS = {"colmap": via_colmap, "llff": via_llff, "transforms": via_transforms, "mitsuba": via_mitsuba}


def assert_same_camera(a: Camera, b: Camera) -> None:
    np.testing.assert_allclose(a.world_from_cam, b.world_from_cam, atol=1e-9)
    np.testing.assert_allclose([a.fx, a.fy, a.cx, a.cy], [b.fx, b.fy, b.cx, b.cy], rtol=1e-9)
    assert (a.width, a.height) == (b.width, b.height)


@pytest.mark.parametrize("first,second", list(itertools.product(CONVERSIONS, repeat=2)))
def test_round_trip_through_every_pair(first, second):
    centred = "llff" in (first, second)  # LLFF holds only a centred principal point
    for cam in random_cameras(5, centred=centred, seed=len(first) * 7 + len(second)):
        assert_same_camera(CONVERSIONS[second](CONVERSIONS[first](cam)), cam)


def test_transforms_per_frame_intrinsics():
    cams = random_cameras(4, centred=False, seed=3)
    meta = camera.to_transforms(cams, [f"images/{i}.png" for i in range(4)])
    assert "fl_x" not in meta and all("fl_x" in fr for fr in meta["frames"])  # they differ: per frame
    for cam, frame in zip(cams, meta["frames"]):
        assert_same_camera(camera.from_transforms_frame(meta, frame), cam)


def test_transforms_shared_intrinsics_at_top():
    rng = np.random.default_rng(4)
    cams = [Camera(random_pose(rng), 90.0, 90.0, 40.0, 30.0, 80, 60) for _ in range(3)]
    meta = camera.to_transforms(cams, ["a", "b", "c"])
    assert meta["fl_x"] == 90.0 and all("fl_x" not in fr for fr in meta["frames"])
    for cam, frame in zip(cams, meta["frames"]):
        assert_same_camera(camera.from_transforms_frame(meta, frame), cam)


def test_transforms_camera_angle_x_only():
    # NeRF-synthetic files hold only camera_angle_x: focal from it and the image width, centred point.
    cam = random_cameras(1, centred=True, seed=5)[0]
    meta = {"camera_angle_x": 2 * math.atan(cam.width / (2 * cam.fx)),
            "frames": [{"file_path": "r_0", "transform_matrix": camera.to_nerf_matrix(cam).tolist()}]}
    got = camera.from_transforms_frame(meta, meta["frames"][0], image_size=(cam.width, cam.height))
    assert_same_camera(got, cam)
    with pytest.raises(ValueError, match="image size"):
        camera.from_transforms_frame(meta, meta["frames"][0])


def test_nerf_matrix_axes():
    # OpenGL camera: +y up, +z back. A camera looking along world +y with z up has its back along -y.
    m = camera.to_nerf_matrix(Camera(camera.look_at([0, 0, 0], [0, 1, 0]), 1, 1, 0, 0, 1, 1))
    np.testing.assert_allclose(m[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)


def test_mitsuba_axes():
    # Mitsuba camera: +x left, +y up, +z forward; same camera as above.
    m = camera.mitsuba_to_world(Camera(camera.look_at([0, 0, 0], [0, 1, 0]), 1, 1, 0, 0, 1, 1))
    np.testing.assert_allclose(m[:3, :3], [[-1, 0, 0], [0, 0, 1], [0, 1, 0]], atol=1e-12)


# ---------------------------------------------------------------- projection

def test_look_at_puts_target_at_principal_point():
    rng = np.random.default_rng(6)
    for _ in range(20):
        eye, target = rng.uniform(-5, 5, 3), rng.uniform(-1, 1, 3)
        cam = Camera(camera.look_at(eye, target), 100.0, 100.0, 61.5, 40.25, 120, 80)
        u, v, z = camera.project(cam, target[None])
        np.testing.assert_allclose([u[0], v[0], z[0]], [61.5, 40.25, np.linalg.norm(target - eye)], atol=1e-9)


def test_project_known_points():
    # Camera at (0, -5, 0) looking at the origin, z up: world +x is image right, world +z image up.
    cam = Camera(camera.look_at([0, -5, 0], [0, 0, 0]), 100.0, 100.0, 50.0, 40.0, 100, 80)
    u, v, z = camera.project(cam, np.array([[1.0, 0, 0], [0, 0, 2.0], [0, 5.0, 0]]))
    np.testing.assert_allclose(u, [50 + 100 * 1 / 5, 50, 50])  # u = cx + fx * x / z
    np.testing.assert_allclose(v, [40, 40 - 100 * 2 / 5, 40])
    np.testing.assert_allclose(z, [5, 5, 10])


def test_pixel_rays_invert_projection():
    cam = random_cameras(1, centred=False, seed=7)[0]
    u, v = np.array([0.5, 10.0, cam.width - 0.5]), np.array([0.5, 20.0, cam.height - 0.5])
    o, d = camera.pixel_rays(cam, u, v)
    pu, pv, pz = camera.project(cam, o + 3.0 * d)
    np.testing.assert_allclose([pu, pv], [u, v], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)


def test_orbit_poses_look_at_centre():
    poses = camera.orbit_poses([0.1, 0.2, 0.3], 4.0, 30.0, 8)
    cam = lambda m: Camera(m, 50.0, 50.0, 25.0, 25.0, 50, 50)  # noqa: E731
    for m in poses:
        u, v, z = camera.project(cam(m), np.array([[0.1, 0.2, 0.3]]))
        np.testing.assert_allclose([u[0], v[0], z[0]], [25, 25, 4], atol=1e-9)
        assert m[2, 3] - 0.3 == pytest.approx(4.0 * math.sin(math.radians(30)))


# ---------------------------------------------------------------- refusals

@pytest.mark.parametrize("bad,message", [
    (np.full((4, 4), np.nan), "NaN"),
    (np.diag([2.0, 2.0, 2.0, 1.0]), "orthonormal"),
    (np.diag([-1.0, 1.0, 1.0, 1.0]), "orthonormal"),
    (np.eye(3), "shape"),
    (np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0.5, 0, 0, 1]]), "last row"),
])
def test_rigid_problem_catches_bad_poses(bad, message):
    assert message in camera.rigid_problem(bad)
    with pytest.raises(ValueError, match=message):
        Camera(bad, 1.0, 1.0, 0.5, 0.5, 1, 1)


def test_rigid_problem_accepts_rigid():
    assert camera.rigid_problem(random_pose(np.random.default_rng(8))) is None


def test_llff_refuses_what_it_cannot_hold():
    pose = np.eye(4)
    with pytest.raises(ValueError, match="principal point"):
        camera.to_llff_row(Camera(pose, 50.0, 50.0, 33.0, 20.0, 60, 40), 1.0, 2.0)
    with pytest.raises(ValueError, match="fx == fy"):
        camera.to_llff_row(Camera(pose, 50.0, 51.0, 30.0, 20.0, 60, 40), 1.0, 2.0)


def test_llff_rows_reject_bad_rows():
    row = camera.to_llff_row(Camera(np.eye(4), 50.0, 50.0, 30.0, 20.0, 60, 40), 1.0, 2.0)
    with pytest.raises(ValueError, match="shape"):
        camera.from_llff_rows(row[None, :15])
    with pytest.raises(ValueError, match="row 1"):
        camera.from_llff_rows(np.stack([row, np.where(np.arange(17) == 3, np.nan, row)]))


def test_mitsuba_refuses_non_square_pixels():
    with pytest.raises(ValueError, match="square pixels"):
        camera.mitsuba_perspective(Camera(np.eye(4), 50.0, 60.0, 30.0, 20.0, 60, 40))
