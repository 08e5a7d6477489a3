"""Object masks: fit the object alone, over a chosen background colour.

A mask is an image per photo (white = object, black = background, grey = partial coverage; an alpha band,
when it has one, is the coverage), found in the masks folder (in the photo's own subfolder) under the photo's
stem or full name plus any extension Pillow reads, in any case: for DSC_0007.JPG, ``DSC_0007.png``,
``dsc_0007.jpg``, ``DSC_0007.JPG.png`` (COLMAP's convention) or ``DSC_0007.JPG`` itself. Two candidates for
one photo are refused. Masks are decoded as photos are (radiance.data.pixels); JPEG masks, whose edges ring,
are thresholded at 0.5. Each photo becomes ``mask * photo + (1 - mask) * background``, so the field learns
the object and the known background stands behind it (no background grid is needed, and the orbit GIF shows
just the object).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import PIL.Image

from radiance.data.pixels import LOSSY_FORMATS, decode, image_info
from radiance.data.readers import one_line
from radiance.errors import InputError

LUMA = np.array([0.299, 0.587, 0.114], np.float32)  # ITU-R 601-2, as Pillow converts RGB to L
THRESHOLD = 0.5


def readable_extensions() -> frozenset[str]:
    """Lower-case file extensions ('.png', ...) of every format Pillow can open."""
    PIL.Image.init()
    return frozenset(ext for ext, fmt in PIL.Image.registered_extensions().items() if fmt in PIL.Image.OPEN)


def mask_path(masks_dir: Path, image_name: str, listing: dict[Path, list[Path]]) -> tuple[Path, str]:
    """The mask file for ``image_name`` and its naming rule ('<stem>.png', '<name>.png', ...); InputError
    naming what was looked for when there is none, or naming both when two files match.

    listing: folder -> its files, filled as folders are first listed (one listing per folder).
    """
    name = Path(image_name)
    folder = masks_dir / name.parent
    if folder not in listing:
        exts = readable_extensions()
        try:
            files = sorted(folder.iterdir()) if folder.is_dir() else []
        except OSError as exc:
            raise InputError(f"{folder}: cannot list the masks ({one_line(exc)})") from None
        listing[folder] = [f for f in files if not f.name.startswith(".") and f.suffix.lower() in exts]
    stem, full = name.stem.lower(), name.name.lower()
    found = [f for f in listing[folder] if f.stem.lower() in (stem, full) and f.is_file()]
    if not found:
        raise InputError(f"{masks_dir} has no mask for {image_name} (looked for {name.stem}.* and {name.name}.* "
                         f"in any image format and case, e.g. {name.stem}.png); add one, or drop --masks")
    if len(found) > 1:
        raise InputError(f"{folder} has two masks for {image_name}: {found[0].name} and {found[1].name}; "
                         f"keep one")
    rule = "<stem>" if found[0].stem.lower() == stem else "<name>"
    return found[0], rule + found[0].suffix.lower()


def read_mask(path: Path) -> np.ndarray:
    """(H, W) float32 coverage in [0, 1] of a mask: its alpha band, else its gray (or RGB luma) values; 0 or 1
    for a JPEG mask (thresholded at 0.5)."""
    pixels = decode(path, "mask image")
    if pixels.alpha is not None:
        coverage = pixels.alpha
    else:
        coverage = pixels.values[..., 0] if pixels.values.shape[2] == 1 else pixels.values @ LUMA
    return (coverage >= THRESHOLD).astype(np.float32) if pixels.lossy else coverage


def masks_for(masks_dir, names, background: np.ndarray, photo_size: tuple[int, int]):
    """(masked, convention): masked(i, image (H, W, 3) sRGB) -> the image composited over ``background`` (3,)
    by the mask of names[i]; convention: how the masks were found, e.g. '<stem>.jpg per photo (JPEG,
    thresholded at 0.5)'. Masks have the photos' full (W, H) ``photo_size``. Checks the folder, finds every
    mask and reads each one's header first."""
    masks_dir = Path(masks_dir)
    if not masks_dir.is_dir():
        raise InputError(f"--masks {masks_dir} is not a folder; pass the folder of per-photo masks")
    listing: dict[Path, list[Path]] = {}
    found = [mask_path(masks_dir, name, listing) for name in names]
    rules = []
    for path, rule in found:
        w, h, fmt = image_info(path, "mask image")
        if (w, h) != tuple(photo_size):
            raise InputError(f"{path} is {w}x{h} but its photo is {photo_size[0]}x{photo_size[1]}; "
                             f"masks must match their photos pixel for pixel")
        rules.append((rule, f" ({fmt}, thresholded at {THRESHOLD})" if fmt in LOSSY_FORMATS else ""))
    paths = [path for path, _ in found]

    def masked(i: int, image: np.ndarray) -> np.ndarray:
        m = read_mask(paths[i])[..., None]
        return m * image + (1.0 - m) * background

    return masked, _convention(rules)


def _convention(rules: list[tuple[str, str]]) -> str:
    """Words for the (rule, note) each photo's mask was found by: '<stem>.png per photo', or counts of each."""
    counts = Counter(rules)
    if len(counts) == 1:
        (rule, note), = counts
        return f"{rule} per photo{note}"
    return ", ".join(f"{rule}{note} for {n} photo{'s' if n > 1 else ''}" for (rule, note), n in counts.items())
