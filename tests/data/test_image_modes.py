"""Every image mode Pillow opens is decoded to its stored values over their full scale, or refused in one line.

Each case writes one photo of an LLFF folder in that mode, loads the folder and compares the photo with
values worked out from the samples written (8-bit / 255, 16-bit / 65535, alpha over white).
"""

from __future__ import annotations

import re

import numpy as np
import PIL.Image
import PIL.ImageOps
import pytest
from datasets import H, W, make_llff, write_png16

from radiance.data import load_dataset
from radiance.data.pixels import decode
from radiance.errors import InputError

RNG = np.random.default_rng(7)
U8 = RNG.integers(0, 256, (H, W, 4), dtype=np.uint8)
U16 = RNG.integers(0, 65536, (H, W, 4), dtype=np.uint16)
PALETTE = RNG.integers(0, 256, (256, 3), dtype=np.uint8)
INDEX = RNG.integers(0, 256, (H, W), dtype=np.uint8)


def over_white(rgb, alpha):
    """(H, W, 3) rgb composited over white by (H, W) alpha, as the loader does by default."""
    return rgb * alpha[..., None] + (1 - alpha[..., None])


def gray3(v):
    return np.repeat(np.asarray(v, np.float64)[..., None], 3, axis=-1)


def palette_image(mode):
    im = PIL.Image.fromarray(INDEX).convert("P")  # an L image as palette indices 0..255
    im.putpalette(PALETTE.ravel().tolist())
    if mode == "PA":
        im = im.convert("PA")
        im.putalpha(PIL.Image.fromarray(U8[..., 3]))
    return im


def write(mode: str, path_stem):
    """Write the photo in ``mode``; returns (its path, the (H, W, 3) values the loader must give)."""
    g8, g16, rgb8, a8 = U8[..., 0] / 255, U16[..., 0] / 65535, U8[..., :3] / 255, U8[..., 3] / 255
    cases = {
        "1": (".png", lambda: PIL.Image.fromarray(U8[..., 0] > 127), gray3(U8[..., 0] > 127)),
        "L": (".png", lambda: PIL.Image.fromarray(U8[..., 0]), gray3(g8)),
        "LA": (".png", lambda: PIL.Image.merge("LA", [PIL.Image.fromarray(U8[..., 0]),
                                                      PIL.Image.fromarray(U8[..., 3])]), over_white(gray3(g8), a8)),
        "RGB": (".png", lambda: PIL.Image.fromarray(U8[..., :3]), rgb8),
        "RGBA": (".png", lambda: PIL.Image.fromarray(U8), over_white(rgb8, a8)),
        "P": (".png", lambda: palette_image("P"), PALETTE[INDEX] / 255),
        "PA": (".tif", lambda: palette_image("PA"), over_white(PALETTE[INDEX] / 255, a8)),
        "I;16": (".png", lambda: PIL.Image.fromarray(U16[..., 0]), gray3(g16)),
        "I;16B": (".tif", lambda: PIL.Image.fromarray(U16[..., 0].astype(">u2")), gray3(g16)),
        "I": (".tif", lambda: PIL.Image.fromarray(U16[..., 0].astype(np.int32)), gray3(g16)),
        "F": (".tif", lambda: PIL.Image.fromarray((U16[..., 0] / 65535).astype(np.float32)), gray3(g16)),
        # Without a colour profile: r = (1 - c)(1 - k), as Pillow converts.
        "CMYK": (".tif", lambda: PIL.Image.frombytes("CMYK", (W, H), U8.tobytes()),
                 (1 - U8[..., :3] / 255) * (1 - U8[..., 3:] / 255)),
    }
    if mode == "YCbCr":  # JPEG's full-range BT.601 conversion
        y, cb, cr = (U8[..., k].astype(np.float64) for k in range(3))
        rgb = np.stack([y + 1.402 * (cr - 128), y - 0.344136 * (cb - 128) - 0.714136 * (cr - 128),
                        y + 1.772 * (cb - 128)], axis=-1)
        cases[mode] = (".tif", lambda: PIL.Image.frombytes("YCbCr", (W, H), U8[..., :3].tobytes()),
                       np.clip(rgb, 0, 255) / 255)
    ext, make, expected = cases[mode]
    path = path_stem.with_suffix(ext)
    im = make()
    assert im.mode == mode
    im.save(path)
    with PIL.Image.open(path) as back:
        assert back.mode == mode  # the file really holds this mode
    return path, expected


def photo_stem(tmp_path):
    """A 2-photo LLFF folder missing photo 000: the path (without extension) to write it at."""
    make_llff(tmp_path, n=2)
    (tmp_path / "images" / "000.png").unlink()
    return tmp_path / "images" / "000"


def loaded(tmp_path):
    """Photo 000 of the folder, (H, W, 3) float32, as the loader gives it."""
    return load_dataset(tmp_path).images[0]


@pytest.mark.parametrize("mode", ["1", "L", "LA", "RGB", "RGBA", "P", "PA", "I;16", "I;16B", "I", "F", "CMYK"])
def test_each_pillow_mode_decodes_to_its_values(tmp_path, mode):
    _, expected = write(mode, photo_stem(tmp_path))
    np.testing.assert_allclose(loaded(tmp_path), expected, atol=1e-6)


def test_ycbcr_goes_through_the_jpeg_conversion(tmp_path):
    _, expected = write("YCbCr", photo_stem(tmp_path))
    np.testing.assert_allclose(loaded(tmp_path), expected, atol=1.5 / 255)  # Pillow's integer arithmetic rounds


def test_16_bit_gray_png_is_not_white(tmp_path):
    # Issue 18 item 7: an I;16 PNG came back as 1.0 everywhere.
    PIL.Image.fromarray(U16[..., 0]).save(photo_stem(tmp_path).with_suffix(".png"))
    got = loaded(tmp_path)
    assert got.min() < 0.01 and got.max() > 0.99
    np.testing.assert_allclose(got[..., 1], U16[..., 0] / 65535, atol=1e-6)


@pytest.mark.parametrize("channels", [2, 3, 4])
def test_16_bit_colour_pngs_keep_all_16_bits(tmp_path, channels):
    samples = U16[..., :channels]
    write_png16(photo_stem(tmp_path).with_suffix(".png"), samples)
    v = samples / 65535
    if channels == 2:
        expected = over_white(gray3(v[..., 0]), v[..., 1])
    else:
        expected = v if channels == 3 else over_white(v[..., :3], v[..., 3])
    np.testing.assert_allclose(loaded(tmp_path), expected, atol=1e-6)  # 8 bits would be off by up to 1 / 255


@pytest.mark.parametrize("compression", [None, "zlib"])
def test_16_bit_rgb_tiff_keeps_all_16_bits(tmp_path, compression):
    tifffile = pytest.importorskip("tifffile")
    rgb = U16[..., :3]
    tifffile.imwrite(photo_stem(tmp_path).with_suffix(".tif"), rgb, photometric="rgb", compression=compression)
    np.testing.assert_allclose(loaded(tmp_path), rgb / 65535, atol=1e-6)


def test_transparency_keys_become_alpha(tmp_path):
    gray = U8[..., 0].copy()
    gray[:, :3] = 40  # the keyed value
    PIL.Image.fromarray(gray).save(photo_stem(tmp_path).with_suffix(".png"), transparency=40)
    np.testing.assert_allclose(loaded(tmp_path), gray3(np.where(gray == 40, 1.0, gray / 255)), atol=1e-6)


@pytest.mark.parametrize("mode, values, message", [
    ("I", np.full((H, W), 70000, np.int32), "outside 0..65535"),
    ("F", np.full((H, W), 2.5, np.float32), "outside [0, 1]"),
    ("F", np.full((H, W), np.nan, np.float32), "outside [0, 1]"),
    ("LAB", None, "mode LAB"),
])
def test_modes_that_cannot_be_read_as_photos_are_refused_in_one_line(tmp_path, mode, values, message):
    im = PIL.Image.new("LAB", (W, H), (50, 10, 10)) if values is None else PIL.Image.fromarray(values)
    assert im.mode == mode
    im.save(photo_stem(tmp_path).with_suffix(".tif"))
    with pytest.raises(InputError, match=re.escape(message)) as err:
        loaded(tmp_path)
    assert "000.tif" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("orientation", range(1, 9))
def test_every_exif_orientation_matches_pillows_transpose(tmp_path, orientation):
    exif = PIL.Image.Exif()
    exif[0x0112] = orientation
    path = tmp_path / "a.png"
    PIL.Image.fromarray(U8[..., :3]).save(path, exif=exif)
    with PIL.Image.open(path) as im:
        upright = np.asarray(PIL.ImageOps.exif_transpose(im))
    np.testing.assert_array_equal(decode(path).values, upright / np.float32(255))
