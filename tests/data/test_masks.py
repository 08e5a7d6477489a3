"""--masks: photos composited over the background by per-photo masks, at any downscale; bad masks named."""

import numpy as np
import PIL.Image
import pytest
from datasets import H, W, make_llff, write_png

from radiance.data import load_dataset
from radiance.errors import InputError


def half_masks(folder, n, w=W, h=H, name="{i:03d}.png"):
    """Masks with the left half object (255), the right half background (0), one grey column at x = 4."""
    m = np.zeros((h, w), np.uint8)
    m[:, : w // 2] = 255
    m[:, 4] = 128
    for i in range(n):
        write_png(folder / name.format(i=i), m)
    return m / 255.0


def test_masks_composite_photos_over_the_background_and_make_it_known(tmp_path):
    make_llff(tmp_path / "scene")
    plain = load_dataset(tmp_path / "scene")
    m = half_masks(tmp_path / "masks", 10)
    ds = load_dataset(tmp_path / "scene", masks=tmp_path / "masks", background=(0.0, 0.0, 0.0))
    assert plain.background is None and np.allclose(ds.background, 0.0)
    np.testing.assert_allclose(ds.images, plain.images * m[None, ..., None], atol=1e-6)
    small = load_dataset(tmp_path / "scene", masks=tmp_path / "masks", background=(0.0, 0.0, 0.0), downscale=2)
    expected = (plain.images * m[None, ..., None])[:, :12, :16].reshape(10, 6, 2, 8, 2, 3).mean(axis=(2, 4))
    np.testing.assert_allclose(small.images, expected, atol=1e-6)


def test_colmap_style_mask_names_and_alpha_masks_are_read(tmp_path):
    make_llff(tmp_path / "scene")
    rgba = np.zeros((H, W, 4), np.uint8)
    rgba[..., 3] = 255  # black pixels, fully opaque alpha: alpha is what counts
    for i in range(10):
        write_png(tmp_path / "masks" / f"{i:03d}.png.png", rgba)
    ds = load_dataset(tmp_path / "scene", masks=tmp_path / "masks")
    np.testing.assert_allclose(ds.images, load_dataset(tmp_path / "scene").images)


@pytest.mark.parametrize("damage, message", [
    ("missing", "has no mask for 003.png"),
    ("size", "is 9x13 but its photo is 17x13"),
    ("corrupt", "not a readable mask image"),
    ("nofolder", "is not a folder"),
])
def test_bad_masks_fail_in_one_line_naming_the_file(tmp_path, damage, message):
    make_llff(tmp_path / "scene")
    half_masks(tmp_path / "masks", 10)
    target = tmp_path / "masks" / "003.png"
    if damage == "missing":
        target.unlink()
    elif damage == "size":
        PIL.Image.new("L", (9, H)).save(target)
    elif damage == "corrupt":
        target.write_bytes(target.read_bytes()[:20])
    masks = tmp_path / ("nowhere" if damage == "nofolder" else "masks")
    with pytest.raises(InputError, match=message) as err:
        load_dataset(tmp_path / "scene", masks=masks)
    assert "\n" not in str(err.value)


# ---------------------------------------------------------------- conventions (issue 17 item 7)

def photos_named(root, pattern, n=10):
    """An LLFF folder whose photos are named ``pattern.format(i=i)`` (PNG data whatever the extension)."""
    make_llff(root, n=n)
    for i in range(n):
        (root / "images" / f"{i:03d}.png").rename(root / "images" / pattern.format(i=i))


def binary_masks(folder, n, name, **save):
    """Left half object (255), right half background (0), saved under ``name.format(i=i)``; (H, W) in {0, 1}."""
    m = np.zeros((H, W), np.uint8)
    m[:, : W // 2] = 255
    for i in range(n):
        write_png(folder / name.format(i=i), m, **save)
    return m / 255.0


def test_jpeg_masks_named_by_stem_are_thresholded_and_reported(tmp_path):
    photos_named(tmp_path / "scene", "DSC_{i:04d}.JPG")
    m = binary_masks(tmp_path / "masks", 10, "DSC_{i:04d}.jpg", quality=60)  # what a masking tool writes
    plain = load_dataset(tmp_path / "scene")
    ds = load_dataset(tmp_path / "scene", masks=tmp_path / "masks", background=(0.0, 0.0, 0.0))
    np.testing.assert_allclose(ds.images, plain.images * m[None, ..., None], atol=1e-6)  # no JPEG ringing left
    assert ds.mask_convention == "<stem>.jpg per photo (JPEG, thresholded at 0.5)"
    assert plain.mask_convention is None


@pytest.mark.parametrize("photo, mask, convention", [
    ("{i:03d}.png", "{i:03d}.png", "<stem>.png per photo"),
    ("{i:03d}.JPG", "{i:03d}.JPG.png", "<name>.png per photo"),  # COLMAP's
    ("dsc_{i:03d}.jpg", "DSC_{i:03d}.PNG", "<stem>.png per photo"),  # any case
    ("{i:03d}.jpg", "{i:03d}.tif", "<stem>.tif per photo"),  # any format Pillow reads
    ("{i:03d}.jpg", "{i:03d}.jpg.webp", "<name>.webp per photo"),
])
def test_each_naming_convention_is_found(tmp_path, photo, mask, convention):
    photos_named(tmp_path / "scene", photo, n=3)
    m = binary_masks(tmp_path / "masks", 3, mask, **({"lossless": True} if mask.endswith("webp") else {}))
    ds = load_dataset(tmp_path / "scene", masks=tmp_path / "masks", background=(0.0, 0.0, 0.0))
    np.testing.assert_allclose(ds.images, load_dataset(tmp_path / "scene").images * m[None, ..., None], atol=1e-6)
    assert ds.mask_convention == convention


def test_mixed_conventions_are_counted(tmp_path):
    make_llff(tmp_path / "scene", n=3)
    binary_masks(tmp_path / "masks", 2, "{i:03d}.png")
    binary_masks(tmp_path / "masks", 1, "002.png.png")
    ds = load_dataset(tmp_path / "scene", masks=tmp_path / "masks")
    assert ds.mask_convention == "<stem>.png for 2 photos, <name>.png for 1 photo"


def test_two_masks_for_one_photo_are_refused(tmp_path):
    make_llff(tmp_path / "scene", n=3)
    binary_masks(tmp_path / "masks", 3, "{i:03d}.png")
    binary_masks(tmp_path / "masks", 1, "000.png.png")
    with pytest.raises(InputError, match="000.png.png") as err:
        load_dataset(tmp_path / "scene", masks=tmp_path / "masks")
    assert "000.png and 000.png.png" in str(err.value) or "000.png.png and 000.png" in str(err.value)
    assert "\n" not in str(err.value)


def test_16_bit_masks_are_read_at_full_scale(tmp_path):
    # A 16-bit mask was clipped to 255 by the 8-bit conversion: everything above 255 / 65535 was object.
    make_llff(tmp_path / "scene", n=2)
    m16 = np.zeros((H, W), np.uint16)
    m16[:, :5], m16[:, 5:9] = 65535, 32768
    for i in range(2):
        (tmp_path / "masks").mkdir(exist_ok=True)
        PIL.Image.fromarray(m16).save(tmp_path / "masks" / f"{i:03d}.png")
    ds = load_dataset(tmp_path / "scene", masks=tmp_path / "masks", background=(0.0, 0.0, 0.0))
    plain = load_dataset(tmp_path / "scene")
    np.testing.assert_allclose(ds.images, plain.images * (m16 / 65535)[None, ..., None], atol=1e-6)
