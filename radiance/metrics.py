"""Image quality metrics of a render against its reference photo."""

from __future__ import annotations

import numpy as np
from skimage.metrics import structural_similarity


def psnr(pred: np.ndarray, truth: np.ndarray) -> float:
    """PSNR in dB of two (H, W, 3) images in [0, 1]; inf when they are equal."""
    mse = float(np.mean((np.asarray(pred, np.float64) - np.asarray(truth, np.float64)) ** 2))
    return float("inf") if mse == 0 else -10.0 * np.log10(mse)


def ssim(pred: np.ndarray, truth: np.ndarray) -> float:
    """SSIM of two (H, W, 3) images in [0, 1] (scikit-image, Gaussian window as in the NeRF papers; a
    3-pixel uniform window for images under 11 pixels on a side)."""
    small = min(pred.shape[:2]) < 11
    return float(structural_similarity(pred, truth, channel_axis=2, data_range=1.0,
                                       gaussian_weights=not small, win_size=None if not small else 3))
