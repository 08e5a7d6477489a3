"""Image files to float arrays: every mode Pillow opens is decoded to [0, 1], or refused naming the file.

Values are the stored samples over their full scale, sRGB-encoded as the file holds them (no colour profile
is applied). By Pillow mode:

- 1, L, LA, P, PA, RGB, RGBA (and RGBX, RGBa, La): 8-bit samples / 255; palette images through their palette;
- I;16, I;16B, I;16L, I;16N, and 16-bit colour (PNG, TIFF): samples / 65535. Pillow has no 16-bit colour
  mode and keeps only each sample's high byte, so such files are decoded a second time for the low bytes;
- I (32-bit integers; Pillow's mode for 16-bit PGM and some TIFFs): / 65535 when every value lies in
  0..65535, else refused;
- F (32-bit float TIFF): taken as already normalised when every value is finite and in [0, 1]; HDR or
  linear float images outside that range are refused (convert them to 8 or 16 bits first);
- CMYK: r = (1 - c)(1 - k) (no colour profile); YCbCr: JPEG's full-range BT.601 conversion;
- any other mode (LAB, HSV, ...): refused.

An alpha band, or a colour key (``info['transparency']``: pixels equal to it are transparent), gives alpha.
EXIF orientation is applied (values 5-8 swap width and height).

Photos to be downscaled are decoded small: a JPEG's decoder scales by 1/2, 1/4 or 1/8 in the DCT (Pillow's
draft mode) when that divides the downscale and the photo's sides, which decodes 4-64x fewer pixels; each
scaled pixel is (within 8-bit rounding) the mean of the block it replaces, and the box average then
finishes the downscale as it would have at full size.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import PIL.Image
from tqdm import tqdm

from radiance.data.lens import undistort
from radiance.data.readers import one_line
from radiance.errors import InputError

ORIENTATION_TAG = 0x0112  # EXIF orientation; values 5-8 rotate by 90 degrees and so swap width and height
IMAGE_ERRORS = (OSError, SyntaxError, ValueError, PIL.Image.DecompressionBombError)
LOSSY_FORMATS = ("JPEG", "MPO")  # what cameras and masking tools write lossily
DCT_SCALES = (8, 4, 2)  # the JPEG decoder's own downscales (Pillow's draft mode)
PROGRESS_MIN_IMAGES = 16  # fewer decode in a moment: no progress bar
CONVERTED = {"P": "RGB", "PA": "RGBA", "La": "LA", "RGBa": "RGBA", "RGBX": "RGB"}  # through Pillow, exactly
FULL_SCALE = {"1": 1, "L": 255, "LA": 255, "RGB": 255, "RGBA": 255, "CMYK": 255, "YCbCr": 255,
              "I;16": 65535, "I;16B": 65535, "I;16L": 65535, "I;16N": 65535, "I": 65535, "F": 1}
WITH_ALPHA = ("LA", "RGBA")
KEYED = ("1", "L", "RGB", "I;16", "I;16B", "I;16L", "I;16N", "I")  # modes a colour key can make transparent
# Pillow's unpacker for the other byte order of 16-bit colour samples: it yields their low bytes.
LOW_BYTE_RAWMODE = {"RGB;16B": "RGB;16L", "RGB;16L": "RGB;16B", "RGBA;16B": "RGBA;16L", "RGBA;16L": "RGBA;16B"}
NATIVE_16 = ";16L" if sys.byteorder == "little" else ";16B"
# EXIF orientation -> the flips and turns that show the image upright (PIL.ImageOps.exif_transpose's).
UPRIGHT = {2: lambda a: a[:, ::-1], 3: lambda a: a[::-1, ::-1], 4: lambda a: a[::-1],
           5: lambda a: a.swapaxes(0, 1), 6: lambda a: np.rot90(a, -1),
           7: lambda a: a.swapaxes(0, 1)[::-1, ::-1], 8: lambda a: np.rot90(a, 1)}


@dataclass(frozen=True)
class Pixels:
    """One decoded image, upright.

    values: (H, W, C) float32 in [0, 1], C = 1 (gray) or 3 (RGB); alpha: (H, W) float32 in [0, 1], or None
    when the file has none; lossy: stored as JPEG (so masks get thresholded); scale: how many times smaller
    than the file's own size the decoder made it (1, or a DCT scale: decode's ``shrink``).
    """

    values: np.ndarray
    alpha: np.ndarray | None
    lossy: bool
    scale: int = 1

    def over(self, background: np.ndarray) -> np.ndarray:
        """(H, W, 3) float32 RGB composited over ``background`` (3,) in sRGB space: rgb * a + bg * (1 - a)."""
        rgb = np.broadcast_to(self.values, self.values.shape[:2] + (3,))
        if self.alpha is None:
            return np.ascontiguousarray(rgb)
        a = self.alpha[..., None]
        return rgb * a + background * (1 - a)


def _unreadable(path: Path, exc: Exception, what: str) -> InputError:
    if isinstance(exc, PIL.UnidentifiedImageError):
        return InputError(f"{path}: not a readable {what} (corrupt, or a format Pillow cannot read); "
                          f"replace or remove it")
    return InputError(f"{path}: not a readable {what} ({one_line(exc)}); replace or remove it")


def image_info(path: Path, what: str = "image") -> tuple[int, int, str]:
    """(width, height) after EXIF orientation, and Pillow's format name, from the file's header."""
    try:
        with PIL.Image.open(path) as im:
            w, h = im.size
            if im.getexif().get(ORIENTATION_TAG, 1) in (5, 6, 7, 8):
                w, h = h, w
            return w, h, im.format or "?"
    except IMAGE_ERRORS as exc:
        raise _unreadable(path, exc, what) from None


def common_size(paths) -> tuple[int, int]:
    """The (width, height) all images share; InputError naming the first that differs."""
    sizes = [image_info(p)[:2] for p in paths]
    for p, s in zip(paths, sizes):
        if s != sizes[0]:
            raise InputError(f"{p} is {s[0]}x{s[1]} but {paths[0].name} is {sizes[0][0]}x{sizes[0][1]}; "
                             f"all images must have one size")
    return sizes[0]


def decode(path: Path, what: str = "image", shrink: int = 1) -> Pixels:
    """The Pixels of one image file (see the module docstring for each mode); InputError naming the file.

    shrink: the downscale the caller will apply; a JPEG whose sides the largest DCT scale dividing it also
    divides is decoded that many times smaller (Pixels.scale says by how much).
    """
    try:
        with PIL.Image.open(path) as im:
            scale = _draft(im, shrink)
            samples, full, mode = _samples(path, im)  # before getexif, which loads some formats' pixels
            orientation = im.getexif().get(ORIENTATION_TAG, 1)
            key, lossy = im.info.get("transparency"), im.format in LOSSY_FORMATS
    except IMAGE_ERRORS as exc:
        raise _unreadable(path, exc, what) from None
    if samples.ndim == 2:
        samples = samples[..., None]
    alpha = None
    if mode in WITH_ALPHA:
        samples, alpha = samples[..., :-1], samples[..., -1] / np.float32(full)
    elif mode in KEYED and isinstance(key, (int, tuple)):
        alpha = np.any(samples != np.asarray(key).reshape(-1)[: samples.shape[2]], axis=-1).astype(np.float32)
    values = _to_rgb(samples, mode, full)
    return Pixels(_upright(values, orientation), None if alpha is None else _upright(alpha, orientation), lossy,
                  scale)


def _draft(im, shrink: int) -> int:
    """Have the JPEG decoder of open image ``im`` scale it down by the largest DCT scale that divides
    ``shrink`` and both stored sides (so blocks align with the box average's); the scale it applied, or 1."""
    w, h = im.size
    if shrink <= 1 or im.format not in LOSSY_FORMATS:
        return 1
    scale = next((s for s in DCT_SCALES if shrink % s == 0 and w % s == 0 and h % s == 0), 1)
    # Pillow picks the largest DCT scale s with w // s >= the asked width: exactly ``scale`` for these sizes
    if scale == 1 or im.draft(im.mode, (w // scale, h // scale)) is None:
        return 1
    return scale


def _upright(a: np.ndarray, orientation) -> np.ndarray:
    """(H, W, ...) ``a`` turned as EXIF ``orientation`` says to show it; unknown values leave it as stored."""
    turn = UPRIGHT.get(orientation) if isinstance(orientation, int) else None
    return np.ascontiguousarray(a if turn is None else turn(a))


def _samples(path: Path, im) -> tuple[np.ndarray, int, str]:
    """(H, W[, C]) stored samples of an open image, their full-scale value and the mode they are in."""
    wide = _wide_colour(path, im)
    if wide is not None:
        return wide, 65535, {2: "LA", 3: "RGB", 4: "RGBA"}[wide.shape[2]]
    mode = im.mode
    if mode in CONVERTED:
        target = "RGBA" if mode == "P" and "transparency" in im.info else CONVERTED[mode]
        im, mode = im.convert(target), target
    if mode not in FULL_SCALE:
        raise InputError(f"{path}: image mode {mode} ({im.format}) is not supported; save it as 8- or 16-bit "
                         f"RGB or grayscale (PNG, JPEG or TIFF)")
    samples = np.asarray(im)
    if mode == "I" and samples.size and (samples.min() < 0 or samples.max() > 65535):
        raise InputError(f"{path}: 32-bit integer samples {samples.min()}..{samples.max()} fall outside 0..65535; "
                         f"save it as an 8- or 16-bit image")
    if mode == "F" and not np.all((samples >= 0) & (samples <= 1)):
        raise InputError(f"{path}: float samples fall outside [0, 1] (or are not finite: an HDR or linear "
                         f"image?); save it as an 8- or 16-bit sRGB image")
    return samples, FULL_SCALE[mode], mode


def _to_rgb(samples: np.ndarray, mode: str, full: int) -> np.ndarray:
    """(H, W, C) float32 in [0, 1] from (H, W, C) samples: CMYK and YCbCr to RGB, everything else / full."""
    if mode == "CMYK":
        cmyk = samples.astype(np.float32) / np.float32(full)
        return (1 - cmyk[..., :3]) * (1 - cmyk[..., 3:])
    if mode == "YCbCr":
        y, cb, cr = (samples[..., k].astype(np.float32) for k in range(3))
        rgb = np.stack([y + 1.402 * (cr - 128), y - 0.344136 * (cb - 128) - 0.714136 * (cr - 128),
                        y + 1.772 * (cb - 128)], axis=-1)
        return np.clip(rgb, 0, 255).astype(np.float32) / np.float32(full)
    return samples.astype(np.float32) / np.float32(full)


def _rawmode(tile) -> str:
    """The raw mode Pillow will unpack one tile with ('RGB;16B', ...), native byte order spelt out."""
    args = tile[3]
    raw = args[0] if isinstance(args, tuple) and args else args
    return raw.replace(";16N", NATIVE_16) if isinstance(raw, str) else ""


def _decode_again(path: Path, rawmode: str) -> np.ndarray:
    """The samples of ``path`` unpacked with ``rawmode`` instead of Pillow's own (same codec, same bytes)."""
    with PIL.Image.open(path) as im:
        tiles = []
        for t in im.tile:  # Pillow >= 11: named tuples (some loaders read .args); before: plain tuples
            args = (rawmode,) + tuple(t[3][1:]) if isinstance(t[3], tuple) else rawmode
            tiles.append(t._replace(args=args) if hasattr(t, "_replace") else (t[0], t[1], t[2], args))
        im.tile = tiles
        return np.asarray(im)


def _wide_colour(path: Path, im) -> np.ndarray | None:
    """(H, W, C) uint16 samples of a 16-bit colour image (C = 2 gray + alpha, 3 or 4), else None.

    Pillow unpacks 16-bit colour samples to their high bytes; unpacking the same tiles as the other byte order
    gives the low bytes. 16-bit gray + alpha PNGs are unpacked as raw RGBA bytes: gray high, gray low,
    alpha high, alpha low.
    """
    rawmodes = {_rawmode(t) for t in im.tile}
    if len(rawmodes) != 1:
        return None
    rawmode = rawmodes.pop()
    if rawmode == "LA;16B":
        b = _decode_again(path, "RGBA").astype(np.uint16)
        return np.stack([b[..., 0] << 8 | b[..., 1], b[..., 2] << 8 | b[..., 3]], axis=-1)
    if rawmode not in LOW_BYTE_RAWMODE:
        return None
    low = _decode_again(path, LOW_BYTE_RAWMODE[rawmode]).astype(np.uint16)
    return np.asarray(im).astype(np.uint16) << 8 | low


def background_colour(background) -> np.ndarray:
    """(3,) float32 sRGB background in [0, 1]; InputError otherwise."""
    try:
        bg = np.asarray(background, dtype=np.float32).reshape(3)
    except (TypeError, ValueError):
        raise InputError(f"background must be 3 numbers in [0, 1], got {background!r}") from None
    if not np.all((bg >= 0) & (bg <= 1)):
        raise InputError(f"background must be 3 numbers in [0, 1], got {background!r}")
    return bg


def box_mean(img: np.ndarray, factor: int) -> np.ndarray:
    """(H // f, W // f, 3) mean of each f x f block of an (H, W, 3) image, cropped to multiples of f."""
    if factor == 1:
        return img
    h, w = img.shape[0] // factor, img.shape[1] // factor
    return img[:h * factor, :w * factor].reshape(h, factor, w, factor, 3).mean(axis=(1, 3), dtype=np.float32)


def read_images(paths, background: np.ndarray, factor: int, masked=None, cameras=None, distortion=None,
                progress: bool = True) -> tuple[np.ndarray, bool]:
    """(N, H // factor, W // factor, 3) float32 images, decoded (JPEGs at a DCT scale where one fits:
    decode), undistorted and box-averaged one at a time, and whether any had alpha (and so was composited
    over ``background`` (3,)).

    masked(i, image): the (H, W, 3) image after its mask (radiance.data.masks), applied at full size (so
    masked photos are decoded whole). distortion: (N,) radiance.data.lens.Distortion or None per photo, with
    cameras (N,) its full-size Camera: a photo with one is resampled to that pinhole camera. progress: a bar
    on stderr while many images decode (a terminal only).
    """
    out, composited = None, False
    quiet = True if not progress or len(paths) < PROGRESS_MIN_IMAGES else None  # None: tqdm's terminal check
    for i, p in enumerate(tqdm(paths, desc="decoding images", unit="image", file=sys.stderr, leave=False,
                               disable=quiet)):
        pixels = decode(p, shrink=factor if masked is None else 1)
        img = pixels.over(background)
        img = img if masked is None else masked(i, img)
        if distortion is not None and distortion[i] is not None:
            img = undistort(img, cameras[i].scaled(pixels.scale), distortion[i])
        img = box_mean(img, factor // pixels.scale)
        composited |= pixels.alpha is not None
        if out is None:
            out = np.empty((len(paths),) + img.shape, dtype=np.float32)
        if img.shape != out.shape[1:]:
            raise InputError(f"{p} decodes to {img.shape[1]}x{img.shape[0]}, unlike {paths[0].name}; "
                             f"all images must have one size")
        out[i] = img
    return out, composited
