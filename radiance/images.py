"""Images in and out: sRGB encoding, 8-bit conversion, false-colour depth and error maps, photo thumbnails,
and the one PNG and one EXR writer.

Float images are (H, W, 3) float32: sRGB-encoded values in [0, 1], as photos and renders are, unless a
name says linear (EXR files hold linear RGB). Both writers replace their file atomically
(radiance.files.atomic_path): a failed or interrupted write leaves the old file or none, never half of one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import PIL.Image  # before anything that may import pycolmap: Pillow's PNG encoder crashes when imported after it

from radiance.files import atomic_path

ERROR_FULL_SCALE = 0.25  # mean absolute error (per channel) that error_image shows at the top of its scale


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] -> linear RGB (IEC 61966-2-1), float64, same shape."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """Linear RGB -> sRGB-encoded values, clipped to [0, 1], float64, same shape."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def to_uint8(rgb: np.ndarray) -> np.ndarray:
    """Float image in [0, 1] (clipped) -> uint8 of the same shape, rounded to the nearest level."""
    return np.round(np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def depth_colors(depth: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 colour-mapped (H, W) depth: turbo from near (red) to far (blue) over the 1st to 99th
    percentile of the depths > 0; 0 (no surface) is black."""
    from matplotlib import colormaps

    valid = depth > 0
    out = np.zeros((*depth.shape, 3), dtype=np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [1, 99])
        t = np.clip((depth - lo) / max(hi - lo, 1e-9), 0, 1)
        out[valid] = (colormaps["turbo_r"](t[valid])[:, :3] * 255).astype(np.uint8)
    return out


def error_image(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 heat map (inferno) of the per-pixel absolute error of two (H, W, 3) images, the mean
    over channels, 0 to ERROR_FULL_SCALE mapped to the full scale."""
    from matplotlib import colormaps

    err = np.clip(np.abs(pred - truth).mean(axis=2) / ERROR_FULL_SCALE, 0, 1)
    return (colormaps["inferno"](err)[..., :3] * 255).astype(np.uint8)


def thumbnail(path: Path | str, size: int) -> np.ndarray:
    """(h, w, 3) uint8 of the photo file ``path`` (EXIF orientation applied), ``size`` pixels on its long side
    at most."""
    from PIL import ImageOps

    with PIL.Image.open(path) as im:
        im.draft("RGB", (size, size))  # JPEG: decode at a fraction of full size
        im = ImageOps.exif_transpose(im).convert("RGB")
        im.thumbnail((size, size))
        return np.asarray(im)


def write_png(path: Path | str, pixels: np.ndarray) -> None:
    """Write (H, W, 3) RGB or (H, W) grey uint8 ``pixels`` as a PNG file."""
    with atomic_path(path) as tmp:
        PIL.Image.fromarray(np.ascontiguousarray(pixels)).save(tmp, format="PNG")


def write_exr(path: Path | str, image: np.ndarray) -> None:
    """Write a (H, W, 3) linear RGB or (H, W) single-channel ("Y") float32 image as a ZIP-compressed EXR."""
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    channels = {"RGB" if image.ndim == 3 else "Y": np.ascontiguousarray(image, dtype=np.float32)}
    with atomic_path(path) as tmp, OpenEXR.File(header, channels) as f:
        tmp.touch()  # an unwritable folder fails here, as an OSError that atomic_path words for the user
        try:
            f.write(str(tmp))
        except RuntimeError as exc:  # OpenEXR reports I/O errors (a full disk) as RuntimeError
            raise OSError(str(exc)) from None
