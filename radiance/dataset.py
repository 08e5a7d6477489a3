"""Dataset: cameras + images + split, read from LLFF, transforms.json, COLMAP and synth folders.

Images are (N, H, W, 3) float32 in [0, 1], sRGB-encoded as the photos store them (PNG/JPEG values / 255);
fields are fitted to, and PSNR is measured on, these values, as NeRF benchmarks do. Linear EXRs that
`radiance synth` writes beside its PNGs are for users, not the loaders.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from radiance.camera import Camera


@dataclass(frozen=True)
class Dataset:
    """A posed image set and its train/test split.

    root: the folder it was read from; format: 'synth', 'llff', 'transforms' or 'colmap'.
    names: (N,) image file names, in the order of cameras and images.
    cameras: (N,) Camera, OpenCV axes, world units.
    images: (N, H, W, 3) float32 sRGB-encoded in [0, 1] (RGBA already composited over the background).
    train, test: int64 indices into names; disjoint.
    bbox: (2, 3) float64 world-space [min, max] of the region to model, or None when unknown.
    bounds: (N, 2) float64 near/far distance per image (world units), or None when unknown.
    """

    root: Path
    format: str
    names: tuple[str, ...]
    cameras: tuple[Camera, ...]
    images: np.ndarray
    train: np.ndarray
    test: np.ndarray
    bbox: np.ndarray | None = None
    bounds: np.ndarray | None = None

    @property
    def height(self) -> int:
        return self.images.shape[1]

    @property
    def width(self) -> int:
        return self.images.shape[2]
