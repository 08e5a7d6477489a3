"""Object masks: fit the object alone, over a chosen background colour.

A mask is a grayscale image per photo (white = object, black = background, grey = partial coverage),
found in the masks folder as ``<stem>.png``, ``<name>.png`` (COLMAP's convention) or ``<name>``. Each
photo becomes ``mask * photo + (1 - mask) * background``, so the field learns the object and the known
background stands behind it (no background grid is needed, and the orbit GIF shows just the object).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import PIL.Image

from radiance.errors import InputError


def mask_path(masks_dir: Path, image_name: str) -> Path:
    """The mask file for ``image_name``; InputError naming what was looked for when there is none."""
    stem = Path(image_name).stem
    for candidate in (f"{stem}.png", f"{image_name}.png", image_name):
        path = masks_dir / candidate
        if path.is_file():
            return path
    raise InputError(f"{masks_dir} has no mask for {image_name} (looked for {stem}.png and {image_name}.png); "
                     f"add one, or drop --masks")


def read_mask(path: Path, size: tuple[int, int]) -> np.ndarray:
    """(H, W) float32 coverage in [0, 1] from a grayscale (or RGB, or RGBA's alpha) mask of (W, H) ``size``."""
    try:
        with PIL.Image.open(path) as im:
            im.load()
            if im.size != size:
                raise InputError(f"{path} is {im.size[0]}x{im.size[1]} but its photo is {size[0]}x{size[1]}; "
                                 f"masks must match their photos pixel for pixel")
            band = im.getchannel("A") if im.mode in ("RGBA", "LA") else im.convert("L")
            return np.asarray(band, dtype=np.float32) / 255.0
    except (OSError, SyntaxError, ValueError) as exc:
        raise InputError(f"{path}: not a readable mask image ({' '.join(str(exc).split())}); replace it") from None


def masks_for(masks_dir, names, background: np.ndarray, photo_size: tuple[int, int]):
    """A function (i, image (H, W, 3) sRGB) -> the image composited over ``background`` (3,) by the mask of
    names[i]; masks have the photos' full (W, H) ``photo_size``. Checks the folder and finds every mask first."""
    masks_dir = Path(masks_dir)
    if not masks_dir.is_dir():
        raise InputError(f"--masks {masks_dir} is not a folder; pass the folder of per-photo masks")
    paths = [mask_path(masks_dir, name) for name in names]

    def masked(i: int, image: np.ndarray) -> np.ndarray:
        m = read_mask(paths[i], photo_size)[..., None]
        return m * image + (1.0 - m) * background

    return masked
