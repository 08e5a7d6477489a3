"""Files that would load into nonsense are refused in one line naming the file and the row or frame.

Issue 18 items 8 and 15 (bounds, declared sizes and angles, paths out of the folder, hostile JSON) and the
fisheye lenses that transforms.json can carry but radiance does not model (issue 17 item 6; OpenCV
radial-tangential distortion is undistorted on load instead: tests/data/test_lens.py).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
from datasets import make_colmap, make_instant_ngp, make_llff, make_synth, pixels, write_png

from radiance.data import load_dataset
from radiance.errors import InputError


def load_error(path, **kwargs) -> str:
    with pytest.raises(InputError) as info:
        load_dataset(path, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    return message


def edit_json(path, change) -> None:
    meta = json.loads(path.read_text())
    change(meta)
    path.write_text(json.dumps(meta))


# ---------------------------------------------------------------- near/far bounds

@pytest.mark.parametrize("near, far", [(-1.0, 5.0), (0.0, 5.0), (5.0, 2.0), (3.0, 3.0)])
def test_llff_bounds_must_be_positive_and_ordered(tmp_path, near, far):
    make_llff(tmp_path)
    rows = np.load(tmp_path / "poses_bounds.npy", allow_pickle=False)
    rows[3, 15:17] = near, far
    np.save(tmp_path / "poses_bounds.npy", rows, allow_pickle=False)
    message = load_error(tmp_path)
    assert "poses_bounds.npy" in message and "row 3" in message and "0 < near < far" in message


def test_synth_bounds_are_checked_alike(tmp_path):
    make_synth(tmp_path)
    rows = np.load(tmp_path / "poses_bounds.npy", allow_pickle=False)
    rows[5, 15] = -2.0
    np.save(tmp_path / "poses_bounds.npy", rows, allow_pickle=False)
    message = load_error(tmp_path)
    assert "poses_bounds.npy" in message and "row 5" in message


def test_llff_declared_size_must_be_sane(tmp_path):
    make_llff(tmp_path)
    rows = np.load(tmp_path / "poses_bounds.npy", allow_pickle=False)
    rows[2, [4, 9, 14]] = 13e11, 17e11, 15e11  # h, w, focal: same aspect, same field of view, absurd size
    np.save(tmp_path / "poses_bounds.npy", rows, allow_pickle=False)
    message = load_error(tmp_path)
    assert "poses_bounds.npy" in message and "row 2" in message and "size" in message


# ---------------------------------------------------------------- transforms.json numbers

def frame_error(tmp_path, change) -> str:
    """The error of an instant-ngp folder whose frame 2 (in file order) ``change(frame)`` edited."""
    make_instant_ngp(tmp_path)
    edit_json(tmp_path / "transforms.json", lambda meta: change(meta["frames"][2]))
    message = load_error(tmp_path)
    assert "transforms.json" in message and "frame 2" in message
    return message


def test_absurd_declared_image_size_is_refused(tmp_path):
    # Issue 18 item 8: w = h = 10^12 (with fl_x) loaded as fx 0.00 px, a 180-degree field of view.
    message = frame_error(tmp_path, lambda f: f.update(w=17e11, h=13e11))
    assert "w = 1.7e+12" in message


@pytest.mark.parametrize("key, value, rule", [
    ("w", 0, "whole number of pixels"), ("h", -13, "whole number of pixels"), ("w", 16.5, "whole number"),
    ("w", float("nan"), "whole number"), ("h", "13", "whole number"), ("w", True, "whole number"),
    ("fl_x", float("inf"), "positive"), ("fl_y", 0.0, "positive"), ("cx", float("nan"), "finite"),
    ("fl_x", 1e-9, "field of view"),
])
def test_bad_intrinsics_are_refused(tmp_path, key, value, rule):
    assert rule in frame_error(tmp_path, lambda f: f.update({key: value}))


@pytest.mark.parametrize("angle", [0.0, -0.5, math.pi, 4.0, float("nan")])
def test_camera_angle_x_must_lie_between_0_and_pi(tmp_path, angle):
    def only_angle(f):
        for key in ("fl_x", "fl_y", "camera_angle_y"):
            del f[key]
        f["camera_angle_x"] = angle

    assert "camera_angle_x" in frame_error(tmp_path, only_angle)


@pytest.mark.parametrize("matrix, why", [
    ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, float("nan")], [0, 0, 0, 1]], "NaN"),
    ([[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 4], [0, 0, 0, 1]], "orthonormal"),
    ([[1, 0, 0], [0, 1, 0], [0, 0, 1]], "4x4"),
    ("identity", "transform_matrix"),
])
def test_non_finite_or_non_rigid_transforms_are_refused(tmp_path, matrix, why):
    assert why in frame_error(tmp_path, lambda f: f.update(transform_matrix=matrix))


def test_missing_transform_matrix_is_named(tmp_path):
    assert "transform_matrix" in frame_error(tmp_path, lambda f: f.pop("transform_matrix"))


# ---------------------------------------------------------------- paths out of the dataset folder

@pytest.mark.parametrize("how", ["dotdot", "absolute", "symlink"])
def test_file_paths_that_leave_the_folder_are_refused(tmp_path, how):
    root, outside = tmp_path / "scene", tmp_path / "elsewhere" / "photo.png"
    make_instant_ngp(root)
    write_png(outside, pixels(3))
    if how == "symlink":
        (root / "rgb" / "f2.png").unlink()
        os.symlink(outside, root / "rgb" / "f2.png")
    else:
        target = "../elsewhere/photo.png" if how == "dotdot" else str(outside)
        edit_json(root / "transforms.json", lambda meta: meta["frames"][6].update(file_path=target))
    message = load_error(root)
    assert "transforms.json" in message and "frame 6" in message and "outside" in message


def test_symlinks_within_the_folder_are_followed(tmp_path):
    make_instant_ngp(tmp_path)
    (tmp_path / "rgb" / "f2.png").rename(tmp_path / "rgb" / "real.png")
    os.symlink("real.png", tmp_path / "rgb" / "f2.png")
    np.testing.assert_array_equal(load_dataset(tmp_path).images[2], pixels(2) / np.float32(255))


def test_colmap_image_names_that_leave_the_folder_are_refused(tmp_path):
    make_colmap(tmp_path / "scene", n=3, name="../../elsewhere/{i:03d}.png")
    message = load_error(tmp_path / "scene")
    assert "images.bin" in message and "outside" in message


def test_synth_manifest_names_that_leave_the_folder_are_refused(tmp_path):
    make_synth(tmp_path)

    def climb(manifest):
        manifest["train"][0] = "../../r_003"

    edit_json(tmp_path / "manifest.json", climb)
    message = load_error(tmp_path)
    assert "manifest.json" in message and "../../r_003" in message


# ---------------------------------------------------------------- hostile JSON

@pytest.mark.parametrize("text, words", [
    ("[" * 200_000 + "]" * 200_000, "nested"),  # issue 18 item 15: RecursionError
    ('{"frames": ' + "[" * 200_000 + "]" * 200_000 + "}", "nested"),
    ('{"w": 1' + "0" * 5000 + ', "frames": []}', "cannot read"),  # beyond Python's 4300-digit int limit
    ("[1, 2]", "JSON object"),
    ('{"frames": {"0": {}}}', "'frames' list"),
    ('{"frames": [{"transform_matrix": []}]}', "file_path"),
    ('{"frames": [{"file_path": 7}]}', "file_path"),
    ('{"frames": [1]}', "frame 0"),
])
def test_malformed_transforms_json_fails_in_one_line(tmp_path, text, words):
    (tmp_path / "transforms.json").write_text(text)
    message = load_error(tmp_path)
    assert "transforms.json" in message and words in message


def test_huge_json_is_refused_before_it_is_read(tmp_path):
    with open(tmp_path / "transforms.json", "wb") as f:
        f.truncate(65 * 2**20)  # sparse: costs no disk
    message = load_error(tmp_path)
    assert "transforms.json" in message and "MiB" in message


# ---------------------------------------------------------------- lens distortion

def test_fisheye_distortion_in_transforms_json_is_refused_with_its_coefficients(tmp_path):
    # k1 and p2 are undistorted on load now (test_lens.py); a fisheye's k4 is refused, naming them all.
    make_instant_ngp(tmp_path)
    edit_json(tmp_path / "transforms.json", lambda meta: meta.update(k1=0.01, p2=-0.002, k4=0.01, k3="x"))
    message = load_error(tmp_path)
    assert "transforms.json" in message and "k4 = 0.01" in message and "k3 = 'x'" in message
    assert "undistort" in message and "radiance poses" in message


def test_per_frame_distortion_names_the_frame(tmp_path):
    message = frame_error(tmp_path, lambda f: f.update(k2="0.3"))
    assert "k2 = '0.3'" in message


def test_fisheye_camera_model_is_refused(tmp_path):
    make_instant_ngp(tmp_path)
    edit_json(tmp_path / "transforms.json", lambda meta: meta.update(camera_model="OPENCV_FISHEYE"))
    assert "OPENCV_FISHEYE" in load_error(tmp_path)


def test_zero_distortion_and_pinhole_models_load(tmp_path):
    make_instant_ngp(tmp_path)  # k1 = 0
    edit_json(tmp_path / "transforms.json", lambda meta: meta.update(k2=0.0, p1=0, camera_model="OPENCV"))
    assert load_dataset(tmp_path).format == "transforms"
