"""Every dataset format loads the cameras, pixels, split and bounds that were written, on tiny files."""

from __future__ import annotations

import json

import numpy as np
import PIL.Image
import pytest
from datasets import (H, W, assert_same_cameras, make_cameras, make_colmap, make_instant_ngp, make_llff,
                      make_synth, pixels, write_png)

from radiance import camera
from radiance.data import describe, load_dataset


# ---------------------------------------------------------------- formats

def test_llff_loads_rows_in_name_order_and_holds_out_every_8th(tmp_path):
    cams = make_llff(tmp_path)
    for junk in (".DS_Store", "notes.txt", "Thumbs.db", ".hidden.png"):
        (tmp_path / "images" / junk).write_bytes(b"x")
    ds = load_dataset(tmp_path)
    assert ds.format == "llff" and ds.names == tuple(f"{i:03d}.png" for i in range(10))
    assert_same_cameras(ds.cameras, cams)
    assert ds.images.dtype == np.float32 and ds.images.shape == (10, H, W, 3)
    np.testing.assert_array_equal(ds.images[3], pixels(3) / np.float32(255))
    assert ds.test.tolist() == [0, 8] and ds.train.tolist() == [1, 2, 3, 4, 5, 6, 7, 9]
    np.testing.assert_allclose(ds.bounds[4], [1.4, 10.0])
    # The box is the scene frame's cube (radiance.frame): centred where the orbit's axes meet, the origin.
    assert not ds.frame.forward_facing and np.allclose(ds.frame.center, 0, atol=1e-9)
    np.testing.assert_allclose(ds.bbox, [ds.frame.center - ds.frame.radius, ds.frame.center + ds.frame.radius])


def test_downscale_box_averages_and_keeps_projections(tmp_path):
    cams = make_llff(tmp_path, n=2)
    ds = load_dataset(tmp_path, downscale=2)
    assert ds.images.shape == (2, 6, 8, 3)  # 13x17 cropped to 12x16, then 2x2 means
    block = (pixels(1)[2:4, 4:6] / 255.0).mean(axis=(0, 1))
    np.testing.assert_allclose(ds.images[1, 1, 2], block, atol=1e-6)
    # A point on full-res pixel (u, v) lands on (u / 2, v / 2): same place relative to the pixel grid.
    point = np.array([[0.2, -0.1, 0.3]])
    u, v, _ = camera.project(cams[1], point)
    u2, v2, _ = camera.project(ds.cameras[1], point)
    assert (u2[0], v2[0]) == pytest.approx((u[0] / 2, v[0] / 2))
    assert (ds.cameras[1].width, ds.cameras[1].height) == (8, 6)


@pytest.mark.parametrize("make", [make_synth, make_instant_ngp, make_colmap])
def test_downscale_applies_to_every_format(tmp_path, make):
    make(tmp_path)
    ds = load_dataset(tmp_path, downscale=2)
    assert ds.images.shape[1:] == (6, 8, 3) and {(c.width, c.height) for c in ds.cameras} == {(8, 6)}


def test_llff_uses_images_n_folder_with_resized_intrinsics(tmp_path):
    cams = make_llff(tmp_path, n=3, w=16, h=12)
    for i in range(3):
        write_png(tmp_path / "images_4" / f"{i:03d}.png", pixels(50 + i, 4, 3))
    ds = load_dataset(tmp_path, downscale=4)
    np.testing.assert_array_equal(ds.images[2], pixels(52, 4, 3) / np.float32(255))
    assert (ds.cameras[0].fx, ds.cameras[0].cx, ds.cameras[0].cy) == pytest.approx((cams[0].fx / 4, 2.0, 1.5))


def test_synth_takes_split_bbox_and_bounds_from_its_files(tmp_path):
    cams, names = make_synth(tmp_path)
    ds = load_dataset(tmp_path)
    assert ds.format == "synth" and ds.names == tuple(f"{n}.png" for n in names)
    assert_same_cameras(ds.cameras, cams)
    assert ds.test.tolist() == [0, 1, 2] and ds.train.tolist() == [3, 4, 5, 6, 7]
    np.testing.assert_array_equal(ds.bbox, [[-1, -1, -0.5], [1, 1, 0.5]])
    np.testing.assert_allclose(ds.bounds[:, 1], 6.0 + np.arange(8))


def test_nerf_synthetic_composites_rgba_and_resolves_extensionless_paths(tmp_path):
    cams = make_cameras(5, f=20.0)
    rgba = [pixels(i, channels=4) for i in range(5)]
    for split, idx in (("train", [0, 1, 2]), ("test", [3, 4]), ("val", [0])):
        for k, i in enumerate(idx):
            write_png(tmp_path / split / f"r_{k}.png", rgba[i])
        frames = [{"file_path": f"./{split}/r_{k}", "transform_matrix": camera.to_nerf_matrix(cams[i]).tolist()}
                  for k, i in enumerate(idx)]
        meta = {"camera_angle_x": 2 * np.arctan(W / (2 * 20.0)), "frames": frames}  # NeRF-synthetic: no fl_x, w, h
        (tmp_path / f"transforms_{split}.json").write_text(json.dumps(meta))
    ds = load_dataset(tmp_path)
    assert ds.format == "transforms" and ds.names[3] == "test/r_0.png" and len(ds.names) == 5  # val not read
    assert ds.train.tolist() == [0, 1, 2] and ds.test.tolist() == [3, 4]
    assert_same_cameras(ds.cameras, cams)
    rgb, a = rgba[3][..., :3] / 255.0, rgba[3][..., 3:] / 255.0
    np.testing.assert_allclose(ds.images[3], rgb * a + (1 - a), atol=1e-6)  # over white
    black = load_dataset(tmp_path, background=(0, 0, 0))
    np.testing.assert_allclose(black.images[3], rgb * a, atol=1e-6)


def test_instant_ngp_per_frame_intrinsics_sorted_by_path(tmp_path):
    cams = make_instant_ngp(tmp_path)
    ds = load_dataset(tmp_path)
    assert ds.names == tuple(f"rgb/f{i}.png" for i in range(9))
    assert_same_cameras(ds.cameras, cams)
    assert ds.test.tolist() == [0, 8]


def test_colmap_model_loads_pinhole_cameras_and_point_bounds(tmp_path):
    cams = make_colmap(tmp_path)
    ds = load_dataset(tmp_path)
    assert ds.format == "colmap" and ds.names == tuple(f"{i:03d}.png" for i in range(9))
    assert_same_cameras(ds.cameras, cams)
    assert ds.test.tolist() == [0, 8]
    # The 5 points lie within 0.5 * sqrt(3) of the origin and the cameras 4 from it.
    assert np.all(ds.bounds[:, 0] > 4 - 0.87) and np.all(ds.bounds[:, 1] < 4 + 0.87)


def test_pinhole_colmap_model_is_preferred_over_transforms_and_llff(tmp_path):
    make_colmap(tmp_path, sparse="sparse")  # undistortion writes sparse/ without 0/
    np.save(tmp_path / "poses_bounds.npy", np.zeros((1, 17)), allow_pickle=False)
    (tmp_path / "transforms.json").write_text("{}")
    assert load_dataset(tmp_path).format == "colmap"


def test_distorted_colmap_model_beside_llff_rows_loads_as_llff(tmp_path):
    make_colmap(tmp_path, n=10, model="SIMPLE_RADIAL")  # what LLFF's benchmark folders hold
    (tmp_path / "images" / "unregistered.png").unlink()
    make_llff(tmp_path)
    assert load_dataset(tmp_path).format == "llff"


def test_holdout_every_overrides_any_format(tmp_path):
    make_synth(tmp_path)
    ds = load_dataset(tmp_path, holdout_every=3)
    assert ds.test.tolist() == [0, 3, 6] and ds.train.tolist() == [1, 2, 4, 5, 7]


def test_exif_orientation_is_applied(tmp_path):
    stored = pixels(7, w=13, h=17)  # stored 13 wide, 17 high; EXIF 6 says: rotate 90 degrees clockwise
    exif = PIL.Image.Exif()
    exif[0x0112] = 6
    write_png(tmp_path / "rgb" / "a.png", stored, exif=exif)
    cam = make_cameras(1)[0]  # 17 wide, 13 high: the upright image
    (tmp_path / "transforms.json").write_text(json.dumps(camera.to_transforms([cam, cam], ["rgb/a.png"] * 2)))
    ds = load_dataset(tmp_path, holdout_every=2)
    np.testing.assert_array_equal(ds.images[0], np.rot90(stored, k=-1) / np.float32(255))


def test_describe_summarises_the_folder(tmp_path):
    make_llff(tmp_path)
    text = describe(tmp_path)
    assert "llff" in text and f"10 x {W}x{H} px" in text and "8 train, 2 test" in text
    assert "fx 15.00" in text and "near 1..1.9" in text


def test_background_is_known_for_rgba_and_synth_only(tmp_path):
    make_synth(tmp_path / "synth")
    np.testing.assert_array_equal(load_dataset(tmp_path / "synth").background, [1, 1, 1])  # manifest's
    make_llff(tmp_path / "llff", n=2)
    assert load_dataset(tmp_path / "llff").background is None
    write_png(tmp_path / "llff" / "images" / "001.png", pixels(1, channels=4))
    np.testing.assert_array_equal(load_dataset(tmp_path / "llff", background=(0, 0, 1)).background, [0, 0, 1])
