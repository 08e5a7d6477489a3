"""transforms.json and COLMAP text of known cameras: the normalising similarity, its inverse, quaternions,
and a COLMAP model that pycolmap reads back to the same centres and intrinsics."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from radiance.camera import Camera, from_transforms_frame, look_at
from radiance.export.cameras import (colmap_text, moved_pose, normalizing_similarity, original_pose,
                                     rotation_to_quaternion, transforms_content)
from radiance.poses.model import quat_to_rotation


def cameras() -> list[Camera]:
    """Four cameras around (1, 2, 3) with two sets of intrinsics."""
    target = np.array([1.0, 2.0, 3.0])
    cams = [Camera(look_at(target + [4 * np.cos(a), 4 * np.sin(a), 1.5], target), 50.0, 52.0, 31.5, 30.2, 64, 60)
            for a in np.linspace(0, 4, 3)]
    return cams + [Camera(look_at(target + [0.0, -3.0, 3.0], target), 40.0, 40.0, 32.0, 32.0, 64, 64)]


@pytest.mark.parametrize("seed", range(6))
def test_quaternion_round_trip(seed):
    q = np.random.default_rng(seed).normal(size=4)
    q = q / np.linalg.norm(q) * np.sign(q[0])
    r = quat_to_rotation(q)
    np.testing.assert_allclose(rotation_to_quaternion(r), q, atol=1e-12)
    for flip in (np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])):  # 180-degree turns
        np.testing.assert_allclose(quat_to_rotation(rotation_to_quaternion(flip @ r)), flip @ r, atol=1e-12)


def test_similarity_puts_the_box_in_the_unit_cube_with_up_along_z():
    box_min, box_max, up = np.array([-1.0, 0.0, 2.0]), np.array([3.0, 2.0, 3.0]), np.array([0.0, 1.0, 1.0]) / 2**0.5
    applied, scale = normalizing_similarity(box_min, box_max, up)
    move = lambda p: scale * (applied[:, :3] @ p + applied[:, 3])  # noqa: E731
    np.testing.assert_allclose(move(0.5 * (box_min + box_max)), 0.0, atol=1e-12)
    assert scale == pytest.approx(0.5)  # longest side 4 -> 2
    np.testing.assert_allclose(applied[:, :3] @ up, [0.0, 0.0, 1.0], atol=1e-12)
    assert np.linalg.det(applied[:, :3]) == pytest.approx(1.0)
    cam = cameras()[0]
    moved = moved_pose(cam.world_from_cam, applied, scale)
    np.testing.assert_allclose(moved[:3, 3], move(cam.center), atol=1e-12)
    np.testing.assert_allclose(original_pose(moved, applied, scale), cam.world_from_cam, atol=1e-12)


def test_transforms_content_records_the_move_and_undoes_to_the_cameras():
    cams = cameras()
    content = json.loads(json.dumps(transforms_content(cams, [f"images/{i}.png" for i in range(4)],
                                                       [-1, -1, -1], [3, 5, 7], [0, 0, 1], known_background=True)))
    assert list(content)[0] == "generator" and content["camera_model"] == "OPENCV"
    assert content["aabb_scale"] == 1 and content["k1"] == content["p2"] == 0
    applied, scale = np.asarray(content["applied_transform"]), content["applied_scale"]
    for cam, frame in zip(cams, content["frames"]):
        back = from_transforms_frame(content, frame)
        np.testing.assert_allclose(original_pose(back.world_from_cam, applied, scale), cam.world_from_cam, atol=1e-9)
        assert (back.fx, back.fy, back.cx, back.cy, back.width, back.height) == (
            cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height)
        assert np.abs(np.asarray(frame["transform_matrix"])[:3, 3]).max() < 4  # cameras near the unit cube


def test_colmap_text_reads_back_in_pycolmap(tmp_path):
    cams, points = cameras(), np.array([[0.5, 1.0, 2.0], [1.0, 2.0, 3.0]])
    for name, text in colmap_text(cams, [f"v{i}.png" for i in range(4)], points).items():
        (tmp_path / name).write_text(text)
    # pycolmap in a child process: in one process with Pillow it can corrupt the heap
    script = ("import json, sys, pycolmap\nr = pycolmap.Reconstruction(sys.argv[1])\n"
              "print(json.dumps({'images': {im.name: [list(im.projection_center()), im.camera_id] "
              "for im in r.images.values()}, 'cameras': {i: [c.model.name, c.width, c.height, list(c.params)] "
              "for i, c in r.cameras.items()}, 'points': [list(p.xyz) for p in r.points3D.values()]}))")
    done = subprocess.run([sys.executable, "-c", script, str(tmp_path)], capture_output=True, text=True, check=True)
    model = json.loads(done.stdout)
    assert len(model["cameras"]) == 2 and len(model["images"]) == 4
    for i, cam in enumerate(cams):
        centre, camera_id = model["images"][f"v{i}.png"]
        np.testing.assert_allclose(centre, cam.center, atol=1e-9)
        assert model["cameras"][str(camera_id)] == ["PINHOLE", cam.width, cam.height, [cam.fx, cam.fy, cam.cx, cam.cy]]
    np.testing.assert_allclose(sorted(model["points"]), points)
