"""Datasets: cameras + images + split, read from every supported folder format behind one loader.

``load_dataset(folder)`` detects the format (radiance.data.dataset lists them; one module each: synth, colmap,
transforms, llff), decodes the pixels (radiance.data.pixels), undistorts photos taken with lens distortion
(radiance.data.lens) and applies --masks (radiance.data.masks); ``describe(folder)`` is what ``radiance
info`` prints; ``training_size(folder)`` reads only the image headers.
"""

from radiance.data.dataset import Dataset, load_dataset, training_size
from radiance.data.describe import describe

__all__ = ["Dataset", "describe", "load_dataset", "training_size"]
