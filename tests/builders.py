"""Inputs that several test folders build: small copies of the beer photos and photos that match nothing.

A helper module, not a test module: fixtures live in conftest.py.
"""

from pathlib import Path

import numpy as np
from PIL import Image

# ../shared/data beside the project (a relative path; the product never needs it).
BEER = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "beer" / "images"


def small_beer(folder: Path, frames, size=(360, 640), prefix="") -> list[str]:
    """Beer frames ``frames`` resized to ``size`` (W, H) as JPEGs in ``folder``; their names."""
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for i in frames:
        name = f"{prefix}{i:04d}.jpg"
        with Image.open(BEER / f"{i:04d}.jpg") as im:
            im.resize(size, Image.LANCZOS).save(folder / name, quality=92)
        names.append(name)
    return names


def noise_photo(path: Path, seed: int, size=(360, 640)):
    """A textured photo that matches nothing: smoothed random noise."""
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 255, (size[1] // 8, size[0] // 8, 3), dtype=np.uint8)
    Image.fromarray(small).resize(size, Image.BICUBIC).save(path, quality=92)
