"""Render paths through given cameras: `--path cameras` (a smooth walk through the photos' cameras) and
`--path FILE.json` (nerfstudio's camera_path.json), from the spline and slerp up to the rendered GIF."""

from __future__ import annotations

import json
import math

import imageio.v3 as iio
import numpy as np
import pytest

from radiance.camera import OPENGL_FROM_OPENCV, Camera, look_at
from radiance.cli import main
from radiance.data import load_dataset
from radiance.errors import InputError
from radiance.render.camera_path import read_camera_path
from radiance.render.interpolate import catmull_rom, interpolate_poses, motion_knots, quaternion, rotation, slerp
from radiance.render.paths import capture_order, path_cameras, path_fps, path_frames


def rot(axis, degrees: float) -> np.ndarray:
    """(3, 3) rotation by ``degrees`` about ``axis`` (Rodrigues)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    a = math.radians(degrees)
    return np.eye(3) + math.sin(a) * kx + (1 - math.cos(a)) * kx @ kx


def pose(r: np.ndarray, t) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, t
    return m


# ---------------------------------------------------------------- spline and slerp

@pytest.mark.parametrize("axis,degrees", [((0, 0, 1), 30), ((1, 2, 3), 170), ((1, 0, 0), 180), ((0, 1, 0), -90)])
def test_quaternions_round_trip(axis, degrees):
    r = rot(axis, degrees)
    np.testing.assert_allclose(rotation(quaternion(r)), r, atol=1e-12)


def test_slerp_turns_evenly_about_the_shared_axis():
    q0, q1 = quaternion(np.eye(3)), quaternion(rot((0, 0, 1), 90))
    for t in (0.0, 0.25, 0.5, 1.0):
        np.testing.assert_allclose(rotation(slerp(q0, q1, t)), rot((0, 0, 1), 90 * t), atol=1e-12)


def test_catmull_rom_passes_through_its_points_and_draws_a_line_through_a_line():
    points = np.array([[0, 0, 0], [1, 2, 0], [3, 1, 1], [4, 4, 2]], float)
    knots = np.array([0.0, 1.0, 2.5, 3.0])
    np.testing.assert_allclose(catmull_rom(points, knots, knots), points, atol=1e-12)
    line = np.outer([0.0, 1.0, 2.0, 3.0], [1.0, -2.0, 0.5])
    t = np.linspace(0, 3, 13)
    np.testing.assert_allclose(catmull_rom(line, np.arange(4.0), t), np.outer(t, [1.0, -2.0, 0.5]), atol=1e-12)


def test_interpolated_poses_hit_every_key_pose_and_stay_rigid():
    keys = [pose(rot((0, 1, 0), 20 * i), [i, math.sin(i), 0]) for i in range(5)]
    frames = interpolate_poses(keys, np.arange(5.0), 41)  # frames 0, 10, ..., 40 fall on the knots
    for m in frames:
        np.testing.assert_allclose(m[:3, :3].T @ m[:3, :3], np.eye(3), atol=1e-12)
    for i, key in enumerate(keys):
        np.testing.assert_allclose(frames[10 * i], key, atol=1e-12)
    np.testing.assert_allclose(frames[5][:3, :3], rot((0, 1, 0), 10), atol=1e-12)  # halfway: slerp
    assert len(interpolate_poses(keys[:1], [0.0], 3)) == 3  # one key: a still path


def test_a_pause_to_turn_still_advances_the_path():
    still = pose(np.eye(3), [0, 0, 0])
    turned = pose(rot((0, 0, 1), 60), [0, 0, 0])
    moved = pose(rot((0, 0, 1), 60), [1, 0, 0])
    knots = motion_knots([still, turned, moved, moved])  # a turn on the spot, a step, a repeated photo
    assert np.all(np.diff(knots) > 0)
    np.testing.assert_allclose(knots[1] - knots[0], knots[2] - knots[1])  # all of the turning, all of the walk


# ---------------------------------------------------------------- camera_path.json

def keyframe(cam: Camera, fov: float) -> dict:
    return {"camera_to_world": (cam.world_from_cam @ OPENGL_FROM_OPENCV).reshape(-1).tolist(), "fov": fov,
            "aspect": 1.5}


def write_camera_path(path, keys: list[dict], **top) -> None:
    path.write_text(json.dumps({"camera_type": "perspective", "render_width": 24, "render_height": 16,
                                **top, "camera_path": keys}))


def two_keyframes(dataset) -> tuple[Camera, Camera]:
    """Two cameras looking at the dataset's box centre from opposite sides of it."""
    centre = dataset.frame.center
    ups = dataset.frame.up
    eye0, eye1 = centre + [3.0, 0.5, 1.0], centre + [-1.0, 3.0, 1.5]
    return tuple(Camera(look_at(e, centre, ups), 10, 10, 12, 8, 24, 16) for e in (eye0, eye1))


@pytest.mark.slow
def test_camera_path_json_renders_n_frames_from_its_first_to_its_last_camera(data, run, tmp_path, capsys):
    dataset = load_dataset(data)
    a, b = two_keyframes(dataset)
    file = tmp_path / "camera_path.json"
    write_camera_path(file, [keyframe(a, 40.0), keyframe(b, 60.0)], fps=10, seconds=0.5)
    assert path_frames(str(file), None) == 5 and path_frames(str(file), 7) == 7 and path_fps(str(file)) == 10

    cams = path_cameras(dataset, str(file), None, 5)
    assert len(cams) == 5 and all((c.width, c.height) == (24, 16) for c in cams)
    np.testing.assert_allclose(cams[0].world_from_cam, a.world_from_cam, atol=1e-9)
    np.testing.assert_allclose(cams[-1].world_from_cam, b.world_from_cam, atol=1e-9)
    assert cams[0].fy == pytest.approx(8 / math.tan(math.radians(20)))  # fov is vertical: H / 2 / tan(fov / 2)
    assert cams[-1].fy == pytest.approx(8 / math.tan(math.radians(30))) and cams[-1].fx == cams[-1].fy
    assert (cams[2].cx, cams[2].cy) == (12, 8)

    copy = tmp_path / "run"
    import shutil

    shutil.copytree(run, copy)
    assert main(["render", str(copy), "--path", str(file), "--no-progress"]) == 0
    capsys.readouterr()
    gif = iio.imread(copy / "render" / "orbit.gif", index=None)
    assert gif.shape[:3] == (5, 16, 24)  # the file's frame count (fps x seconds) and size
    mp4 = iio.imread(copy / "render" / "orbit.mp4", index=None, extension=".mp4")
    assert mp4.shape[:3] == (5, 16, 24)
    assert main(["render", str(copy), "--path", str(file), "--frames", "3", "--no-orbit", "--no-progress"]) == 0


@pytest.mark.parametrize("change,words", [
    (lambda m: m.pop("camera_path"), "no camera_path list"),
    (lambda m: m.update(camera_path=[]), "no camera_path list"),
    (lambda m: m["camera_path"][1].update(camera_to_world=[1, 0, 0]),
     "camera_path[1]: camera_to_world must be 16"),
    (lambda m: m["camera_path"][0].update(camera_to_world=np.diag([2.0, 2, 2, 1]).reshape(-1).tolist()), "not orthonormal"),
    (lambda m: m["camera_path"][0].update(fov=180), "fov = 180"),
    (lambda m: m["camera_path"][0].pop("fov"), "fov = None"),
    (lambda m: m.update(render_width=0), "render_width and render_height"),
    (lambda m: m.update(fps="24"), "fps = '24'"),
    (lambda m: m.update(camera_type="fisheye"), "camera_type 'fisheye'"),
])
def test_bad_camera_path_files_are_refused_in_one_line(tmp_path, change, words):
    cam = Camera(np.eye(4), 10, 10, 12, 8, 24, 16)
    meta = {"render_width": 24, "render_height": 16, "camera_path": [keyframe(cam, 50.0), keyframe(cam, 50.0)]}
    change(meta)
    file = tmp_path / "bad.json"
    file.write_text(json.dumps(meta))
    with pytest.raises(InputError) as info:
        read_camera_path(file)
    message = str(info.value)
    assert "\n" not in message and str(file) in message and words in message, message


@pytest.mark.slow
def test_render_refuses_a_bad_camera_path_before_rendering(run, tmp_path, capsys):
    before = sorted(p.name for p in (run / "render").iterdir()) if (run / "render").exists() else None
    (tmp_path / "broken.json").write_text("{ not json")
    for bad, words in [(tmp_path / "missing.json", "no such file"), (tmp_path / "broken.json", "invalid JSON")]:
        assert main(["render", str(run), "--path", str(bad), "--no-progress"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("radiance render: error:") and words in err[0], err
    assert main(["render", str(run), "--path", "helix"]) == 2
    assert "--path: must be auto, orbit, spiral, cameras or a camera_path.json file" in capsys.readouterr().err
    after = sorted(p.name for p in (run / "render").iterdir()) if (run / "render").exists() else None
    assert after == before


# ---------------------------------------------------------------- --path cameras

def test_the_cameras_path_runs_through_every_photo_in_name_order(data):
    dataset = load_dataset(data)
    order = capture_order(dataset)
    names = sorted(dataset.names)
    assert [c.center.tolist() for c in order] == [dataset.cameras[dataset.names.index(n)].center.tolist()
                                                 for n in names]
    cams = path_cameras(dataset, "cameras", None, 400)
    path = np.stack([c.center for c in cams])
    spacing = np.median(np.linalg.norm(np.diff(np.stack([c.center for c in order]), axis=0), axis=1))
    for photo in order:  # every photo's centre lies on the path (to a fraction of the photos' spacing)
        assert np.min(np.linalg.norm(path - photo.center, axis=1)) < 0.02 * spacing
    np.testing.assert_allclose(cams[0].world_from_cam, order[0].world_from_cam, atol=1e-9)
    np.testing.assert_allclose(cams[-1].world_from_cam, order[-1].world_from_cam, atol=1e-9)
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert steps.max() < 0.1 * spacing  # smooth: no jumps between frames


@pytest.mark.slow
def test_render_along_the_cameras(run, tmp_path, capsys):
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    assert main(["render", str(copy), "--path", "cameras", "--frames", "6", "--no-progress"]) == 0
    capsys.readouterr()
    gif = iio.imread(copy / "render" / "orbit.gif", index=None)
    assert gif.shape[0] == 6
    assert (copy / "render" / "orbit.mp4").is_file()
