"""Bad dataset folders raise one-line InputErrors naming the file; `radiance info DATA` exits 2 on them."""

from __future__ import annotations

import json

import numpy as np
import pytest
from datasets import make_cameras, make_colmap, make_instant_ngp, make_llff, make_synth, pixels, write_png

from radiance import camera, cli
from radiance.data import load_dataset
from radiance.errors import InputError


def load_error(path, **kwargs) -> str:
    with pytest.raises(InputError) as info:
        load_dataset(path, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_pose_rows_must_match_image_count(tmp_path):
    make_llff(tmp_path)
    (tmp_path / "images" / "009.png").unlink()
    message = load_error(tmp_path)
    assert "poses_bounds.npy" in message and "10 pose rows" in message and "9 images" in message


def test_nan_llff_row_is_named(tmp_path):
    make_llff(tmp_path)
    rows = np.load(tmp_path / "poses_bounds.npy", allow_pickle=False)
    rows[3, 5] = np.nan
    np.save(tmp_path / "poses_bounds.npy", rows, allow_pickle=False)
    message = load_error(tmp_path)
    assert "poses_bounds.npy" in message and "row 3" in message and "NaN" in message


def test_non_rigid_transform_names_file_and_frame(tmp_path):
    make_instant_ngp(tmp_path)
    meta = json.loads((tmp_path / "transforms.json").read_text())
    meta["frames"][2]["transform_matrix"][0][0] *= 2.0  # a scaled rotation
    (tmp_path / "transforms.json").write_text(json.dumps(meta))
    message = load_error(tmp_path)
    assert "transforms.json" in message and "frame 2" in message and "orthonormal" in message


def test_truncated_image_is_named(tmp_path):
    make_llff(tmp_path)
    path = tmp_path / "images" / "004.png"
    path.write_bytes(path.read_bytes()[:-60])
    assert "004.png" in load_error(tmp_path)


def test_unreadable_image_is_named(tmp_path):
    make_llff(tmp_path)
    (tmp_path / "images" / "002.png").write_bytes(b"not a png")
    assert "002.png" in load_error(tmp_path)


def test_images_of_different_sizes_are_named(tmp_path):
    make_llff(tmp_path)
    write_png(tmp_path / "images" / "005.png", pixels(5, w=10, h=10))
    message = load_error(tmp_path)
    assert "005.png" in message and "10x10" in message


def test_missing_images_folder(tmp_path):
    np.save(tmp_path / "poses_bounds.npy", np.zeros((2, 17)), allow_pickle=False)
    assert "images" in load_error(tmp_path)


def test_missing_frame_image_is_named(tmp_path):
    make_instant_ngp(tmp_path)
    (tmp_path / "rgb" / "f4.png").unlink()
    message = load_error(tmp_path)
    assert "transforms.json" in message and "rgb/f4.png" in message


def test_missing_synth_image_is_named(tmp_path):
    make_synth(tmp_path)
    (tmp_path / "images" / "r_002.png").unlink()
    assert "r_002.png" in load_error(tmp_path)


def test_invalid_json_is_named(tmp_path):
    make_instant_ngp(tmp_path)
    (tmp_path / "transforms.json").write_text("{ not json")
    assert "transforms.json" in load_error(tmp_path)


def test_distorted_colmap_model_says_undistort(tmp_path):
    make_colmap(tmp_path, n=2, model="SIMPLE_RADIAL")
    message = load_error(tmp_path)
    assert "cameras.bin" in message and "SIMPLE_RADIAL" in message and "undistort" in message


def test_missing_unknown_and_empty_folders(tmp_path):
    assert "does not exist" in load_error(tmp_path / "nope")
    (tmp_path / ".DS_Store").write_bytes(b"x")
    assert "empty" in load_error(tmp_path)
    (tmp_path / "notes.txt").write_text("hi")
    message = load_error(tmp_path)
    assert "unknown dataset format" in message and "poses_bounds.npy" in message and "transforms.json" in message


def test_bad_arguments(tmp_path):
    make_llff(tmp_path, n=2)
    assert "downscale" in load_error(tmp_path, downscale=0)
    assert "holdout_every" in load_error(tmp_path, holdout_every=1)
    assert "downscale 20" in load_error(tmp_path, downscale=20)


def test_single_image_leaves_nothing_to_train_on(tmp_path):
    make_llff(tmp_path, n=1)
    assert "no training images" in load_error(tmp_path)


def test_info_exits_2_with_one_line_on_bad_data_and_0_on_good(tmp_path, capsys):
    make_llff(tmp_path / "good")
    (tmp_path / "bad").mkdir()
    np.save(tmp_path / "bad" / "poses_bounds.npy", np.stack([camera.to_llff_row(make_cameras(1)[0], 1, 2)]),
            allow_pickle=False)
    assert cli.main(["info", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "images" in err
    assert cli.main(["info", str(tmp_path / "good")]) == 0
    assert "llff" in capsys.readouterr().out
