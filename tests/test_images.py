"""radiance.images and radiance.metrics: sRGB round trips, 8-bit rounding, the false-colour maps, the PNG and
EXR writers (pixels back exactly, nothing half-written), PSNR and SSIM on images with known answers."""

import math

import numpy as np
import OpenEXR
import PIL.Image
import pytest

from radiance import images
from radiance.errors import InputError
from radiance.metrics import psnr, ssim


def test_srgb_round_trip_and_known_values():
    c = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(images.linear_to_srgb(images.srgb_to_linear(c)), c, atol=1e-12)
    # the linear segment below 0.04045 (sRGB) and mid grey: sRGB 0.5 is linear 0.214
    assert images.srgb_to_linear(0.04) == pytest.approx(0.04 / 12.92)
    assert images.srgb_to_linear(0.5) == pytest.approx(0.21404, abs=1e-5)
    assert images.linear_to_srgb(np.array([-1.0, 2.0])).tolist() == [0.0, pytest.approx(1.0)]  # clipped


def test_to_uint8_rounds_to_the_nearest_level_and_clips():
    got = images.to_uint8(np.array([-0.5, 0.0, 0.5 / 255, 0.499 / 255, 127.6 / 255, 1.0, 3.0]))
    assert got.tolist() == [0, 0, 0, 0, 128, 255, 255] and got.dtype == np.uint8  # 0.5 rounds to even


def test_depth_colors_black_where_no_surface_and_near_differs_from_far():
    depth = np.array([[0.0, 1.0], [2.0, 3.0]])
    out = images.depth_colors(depth)
    assert out.shape == (2, 2, 3) and out.dtype == np.uint8
    assert out[0, 0].tolist() == [0, 0, 0] and not np.array_equal(out[0, 1], out[1, 1])
    assert images.depth_colors(np.zeros((3, 4))).max() == 0  # nothing seen: all black


def test_error_image_saturates_at_its_full_scale():
    truth = np.zeros((1, 3, 3))
    pred = np.stack([np.full(3, 0.0), np.full(3, images.ERROR_FULL_SCALE), np.full(3, 1.0)])[None]
    out = images.error_image(pred, truth)
    assert out[0, 0].tolist() != out[0, 1].tolist() and out[0, 1].tolist() == out[0, 2].tolist()


def test_png_and_exr_writers_give_the_pixels_back(tmp_path):
    rng = np.random.default_rng(0)
    rgb8 = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    images.write_png(tmp_path / "a.png", rgb8)
    with PIL.Image.open(tmp_path / "a.png") as im:
        assert im.format == "PNG" and np.array_equal(np.asarray(im), rgb8)
    linear = rng.random((5, 7, 3)).astype(np.float32)
    depth = rng.random((5, 7)).astype(np.float32)
    images.write_exr(tmp_path / "a.exr", linear)
    images.write_exr(tmp_path / "d.exr", depth)
    with OpenEXR.File(str(tmp_path / "a.exr")) as f:
        assert np.array_equal(f.channels()["RGB"].pixels, linear)
    with OpenEXR.File(str(tmp_path / "d.exr")) as f:
        assert np.array_equal(f.channels()["Y"].pixels, depth)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.exr", "a.png", "d.exr"]  # no temporary left


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "a.png"
    path.write_bytes(b"old")
    with pytest.raises(TypeError):
        images.write_png(path, np.zeros((2, 2, 3), dtype=np.float64))  # Pillow cannot encode float RGB
    assert path.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["a.png"]
    with pytest.raises(InputError, match="no_such_folder"):
        images.write_exr(tmp_path / "no_such_folder" / "a.exr", np.zeros((2, 2), np.float32))


def test_psnr_of_a_known_error_and_of_equal_images():
    truth = np.zeros((4, 4, 3))
    assert psnr(truth + 0.1, truth) == pytest.approx(20.0)  # MSE 0.01
    assert psnr(truth, truth) == math.inf


def test_ssim_is_one_for_equal_images_and_lower_for_noise():
    img = np.random.default_rng(1).random((16, 16, 3))
    assert ssim(img, img) == pytest.approx(1.0)
    noisy = np.clip(img + np.random.default_rng(2).normal(0, 0.2, img.shape), 0, 1)
    assert ssim(noisy, img) < 0.9
    assert ssim(img[:8, :8], img[:8, :8]) == pytest.approx(1.0)  # small images: a 3-pixel window
