"""--masks: photos composited over the background by per-photo masks, at any downscale; bad masks named."""

import numpy as np
import PIL.Image
import pytest

from radiance.data.dataset import load_dataset
from radiance.errors import InputError
from test_dataset import H, W, make_llff, write_png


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
