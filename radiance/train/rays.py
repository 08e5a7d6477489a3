"""TrainRays: every training pixel of a dataset as a world-space ray with its target colour."""

from __future__ import annotations

from dataclasses import dataclass

import mitsuba as mi
import numpy as np

from radiance.data import Dataset
from radiance.render.image import camera_rays, to_rays


@dataclass
class TrainRays:
    """Every training pixel as a ray: origins, unit directions (Array3f, world), target colours (Array3f,
    sRGB in [0, 1]) and the index of its photo within the training split (UInt32); count: rays."""

    origins: mi.Array3f
    dirs: mi.Array3f
    rgb: mi.Array3f
    count: int
    image: mi.UInt32


def training_rays(dataset: Dataset) -> TrainRays:
    """All rays of the training split, in image-then-row-major order."""
    os_, ds_ = zip(*(camera_rays(dataset.cameras[i]) for i in dataset.train))
    o, d = to_rays(np.concatenate(os_), np.concatenate(ds_))
    rgb = dataset.images[dataset.train].reshape(-1, 3)
    image = np.repeat(np.arange(len(dataset.train), dtype=np.uint32), len(rgb) // len(dataset.train))
    return TrainRays(o, d, mi.Array3f(np.ascontiguousarray(rgb.T, dtype=np.float32)), len(rgb), mi.UInt32(image))
