"""TrainRays: every training pixel of a dataset as a world-space ray with its target colour, and the batch
size that splits one epoch of them into steps."""

from __future__ import annotations

from dataclasses import dataclass

import mitsuba as mi
import numpy as np

from radiance.data import Dataset
from radiance.render.image import camera_rays, to_rays

MIN_STEPS_PER_EPOCH = 64  # a small dataset's epoch still takes this many optimizer steps
MIN_BATCH_RAYS = 1024  # ... unless that would make batches smaller than this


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


def batch_size(rays_per_epoch: int, batch_rays: int) -> int:
    """Rays per step: ``batch_rays`` (cfg.fit.batch_rays, the most), made smaller for a small dataset so that
    an epoch takes MIN_STEPS_PER_EPOCH steps, but not below MIN_BATCH_RAYS (nor ``batch_rays``). 36 photos
    of 64x64 (147 k rays) take 2304-ray steps, 64 per epoch, where 16384-ray ones gave 9."""
    wanted = -(-rays_per_epoch // MIN_STEPS_PER_EPOCH)
    return max(min(batch_rays, MIN_BATCH_RAYS), min(batch_rays, wanted))
