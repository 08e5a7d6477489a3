"""Lens distortion in transforms.json (OpenCV k1 k2 k3 p1 p2) is undistorted on load; fisheye lenses are refused.

The distorted photos are made here, independently of radiance.data.lens: every distorted pixel is traced
back to the pinhole image by inverting the model iteratively (as OpenCV's undistortPoints does) and the
pinhole render is sampled there (scipy). The loader only ever maps forward, so the two meet only if both
hold the same model.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from datasets import make_instant_ngp
from PIL import Image
from scipy.ndimage import map_coordinates

from radiance.cli import main
from radiance.data import describe, load_dataset
from radiance.data.lens import Distortion, distort, undistort
from radiance.data.pixels import box_mean
from radiance.errors import InputError
from radiance.metrics import psnr

LENS = {"k1": -0.6, "k2": 0.2, "p1": 0.006, "p2": -0.004}  # barrel: 5-6 px at the corners of 96 px photos
# The photos are 96 px and load at downscale 2: a 48 px view resampled twice (distorted here, undistorted
# by the loader) at its own size loses 29-30 dB to the two bilinear blurs alone.
DOWNSCALE = 2
BORDER = 4  # pixels (of the 48 px views) left out of the comparison at each side


def pinhole_from_distorted(d: Distortion, xd: np.ndarray, yd: np.ndarray, steps: int = 30):
    """(x, y) normalised pinhole coordinates that ``d`` maps to (xd, yd): fixed-point iteration."""
    x, y = xd.copy(), yd.copy()
    for _ in range(steps):
        r2 = x * x + y * y
        radial = 1 + d.k1 * r2 + d.k2 * r2 ** 2 + d.k3 * r2 ** 3
        x = (xd - 2 * d.p1 * x * y - d.p2 * (r2 + 2 * x * x)) / radial
        y = (yd - d.p1 * (r2 + 2 * y * y) - 2 * d.p2 * x * y) / radial
    return x, y


def distorted_photo(image: np.ndarray, fx: float, fy: float, cx: float, cy: float, d: Distortion) -> np.ndarray:
    """(H, W, 3) what a lens with distortion ``d`` shows, from the (H, W, 3) pinhole ``image``."""
    h, w = image.shape[:2]
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    x, y = pinhole_from_distorted(d, (u - cx) / fx, (v - cy) / fy)
    rows, cols = fy * y + cy - 0.5, fx * x + cx - 0.5
    return np.stack([map_coordinates(image[..., c], [rows, cols], order=1, mode="nearest") for c in range(3)], -1)


def test_the_iterative_inverse_inverts_the_model():
    d = Distortion(**LENS)
    x, y = np.meshgrid(np.linspace(-0.4, 0.4, 9), np.linspace(-0.3, 0.3, 7))
    back = pinhole_from_distorted(d, *distort(d, x, y))
    np.testing.assert_allclose(back, (x, y), atol=1e-9)


def test_undistort_samples_where_the_lens_put_each_pixel():
    # A photo whose every pixel holds its own coordinates: undistorting it must give, at each pinhole pixel,
    # the photo coordinates that the model maps it to (wherever those lie inside the photo).
    from radiance.camera import Camera

    w, h, f = 40, 30, 50.0
    cam = Camera(np.eye(4), f, f, 19.0, 16.0, w, h)
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    photo = np.stack([u, v, np.zeros_like(u)], -1).astype(np.float32)
    d = Distortion(**LENS)
    out = undistort(photo, cam, d)
    xd, yd = distort(d, (u - cam.cx) / f, (v - cam.cy) / f)
    want = np.stack([f * xd + cam.cx, f * yd + cam.cy], -1)
    inside = (want[..., 0] > 0.5) & (want[..., 0] < w - 0.5) & (want[..., 1] > 0.5) & (want[..., 1] < h - 0.5)
    assert inside.mean() > 0.9
    np.testing.assert_allclose(out[..., :2][inside], want[inside], atol=1e-4)
    np.testing.assert_array_equal(undistort(photo, cam, Distortion()), photo)


@pytest.fixture(scope="module")
def lens_scenes(tmp_path_factory):
    """(pinhole, distorted): the same 12 synth views at 96 px as two transforms.json folders, one with the
    renders, one with them seen through LENS and the coefficients in its transforms.json."""
    root = tmp_path_factory.mktemp("lens")
    synth = root / "synth"
    assert main(["synth", "table", str(synth), "--views", "12", "--test-views", "0", "--res", "96", "--spp", "16",
                 "--seed", "1"]) == 0
    meta = json.loads((synth / "transforms.json").read_text())
    pinhole, distorted = root / "pinhole", root / "distorted"
    d = Distortion(**LENS)
    for folder in (pinhole, distorted):
        (folder / "images").mkdir(parents=True)
    for frame in meta["frames"]:
        name = frame["file_path"]
        shutil.copy(synth / name, pinhole / name)
        image = np.asarray(Image.open(synth / name).convert("RGB"), np.float64) / 255
        warped = distorted_photo(image, meta["fl_x"], meta["fl_y"], meta["cx"], meta["cy"], d)
        Image.fromarray(np.round(warped * 255).astype(np.uint8)).save(distorted / name)
    (pinhole / "transforms.json").write_text(json.dumps(meta))
    (distorted / "transforms.json").write_text(json.dumps({**meta, **LENS, "camera_model": "OPENCV"}))
    return pinhole, distorted


def inner_psnr(a: np.ndarray, b: np.ndarray) -> float:
    return psnr(a[:, BORDER:-BORDER, BORDER:-BORDER], b[:, BORDER:-BORDER, BORDER:-BORDER])


def test_distorted_photos_load_as_the_pinhole_renders(lens_scenes):
    pinhole, distorted = lens_scenes
    truth, loaded = load_dataset(pinhole, DOWNSCALE), load_dataset(distorted, DOWNSCALE)
    raw = np.stack([box_mean(np.asarray(Image.open(distorted / n), np.float32) / 255, DOWNSCALE)
                    for n in loaded.names])
    assert loaded.names == truth.names
    assert [c.fx for c in loaded.cameras] == [c.fx for c in truth.cameras]  # the same pinhole intrinsics
    assert inner_psnr(raw, truth.images) < 25  # the lens matters: left distorted, the photos disagree
    assert inner_psnr(loaded.images, truth.images) > 30
    assert "lens" in describe(distorted) and "k1 -0.6" in describe(distorted)


def test_per_frame_coefficients_override_the_files(lens_scenes, tmp_path):
    _, distorted = lens_scenes
    copy = tmp_path / "copy"
    shutil.copytree(distorted, copy)
    meta = json.loads((copy / "transforms.json").read_text())
    for frame in meta["frames"]:
        frame.update({k: 0.0 for k in LENS})  # every frame says: no distortion
    (copy / "transforms.json").write_text(json.dumps(meta))
    raw = load_dataset(copy)
    np.testing.assert_allclose(raw.images[0], np.asarray(Image.open(copy / raw.names[0]), np.float32) / 255)


@pytest.mark.slow
def test_a_fit_on_distorted_photos_scores_as_one_on_pinhole_photos(lens_scenes, tmp_path):
    scores = []
    for folder in lens_scenes:
        run = tmp_path / folder.name
        # the renders' white backdrop, as the synth folder's manifest.json would have told the fit
        assert main(["fit", str(folder), "--out", str(run), "--preset", "tiny", "--downscale", str(DOWNSCALE),
                     "--background", "white", "--outer-res", "0", "--no-progress"]) == 0
        scores.append(json.loads((run / "metrics.json").read_text())[-1]["psnr"])
    pinhole, distorted = scores
    assert pinhole > 15, scores  # a fit that learnt the scene, so that the comparison means something
    assert distorted > pinhole - 1.0, scores


@pytest.mark.parametrize("change,words", [
    ({"camera_model": "OPENCV_FISHEYE"}, "OPENCV_FISHEYE"),
    ({"is_fisheye": True}, "fisheye"),
    ({"k4": 0.01}, "k4 = 0.01 is a fisheye coefficient"),
    ({"k1": "0.1"}, "k1 = '0.1' must be a finite number"),
])
def test_fisheye_lenses_and_bad_coefficients_are_refused_in_one_line(tmp_path, change, words):
    make_instant_ngp(tmp_path)
    meta = json.loads((tmp_path / "transforms.json").read_text())
    (tmp_path / "transforms.json").write_text(json.dumps({**meta, **change}))
    with pytest.raises(InputError) as info:
        load_dataset(tmp_path)
    message = str(info.value)
    assert "\n" not in message and "transforms.json" in message and words in message, message
