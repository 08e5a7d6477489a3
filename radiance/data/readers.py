"""A dataset folder's non-image files (JSON, .npy, image listings), read with one-line errors naming the file.

A dataset may come from anywhere, so what its files say is bounded before it is trusted: JSON files over
MAX_JSON_BYTES or nested too deeply for the parser are refused, and paths they name must stay inside the
dataset folder (``inside``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from radiance.errors import InputError

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp")
MAX_JSON_BYTES = 64 * 2**20  # a 10 000-frame transforms.json with per-frame intrinsics is ~10 MiB


def one_line(exc: BaseException) -> str:
    """An exception's message on one line."""
    return " ".join(str(exc).split())


def why(exc: Exception) -> str:
    """What a KeyError / TypeError / ValueError from reading parsed JSON says, on one line."""
    return f"missing key {exc}" if isinstance(exc, KeyError) else one_line(exc)


def read_json(path: Path) -> dict:
    """A JSON file's top-level object; InputError naming the file when it is missing, huge or malformed."""
    try:
        size = path.stat().st_size
        if size > MAX_JSON_BYTES:
            raise InputError(f"{path} is {size / 2**20:.0f} MiB, over the {MAX_JSON_BYTES // 2**20} MiB a dataset "
                             f"file may have; is it the right file?")
        with open(path, encoding="utf-8") as f:
            meta = json.load(f)
    except FileNotFoundError:
        raise InputError(f"{path} is missing") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: invalid JSON at line {exc.lineno} ({exc.msg})") from None
    except RecursionError:
        raise InputError(f"{path}: JSON nested too deeply to read; is it the right file?") from None
    except (OSError, ValueError) as exc:  # ValueError: also UnicodeDecodeError, ints past Python's digit limit
        raise InputError(f"{path}: cannot read ({one_line(exc)})") from None
    if not isinstance(meta, dict):
        raise InputError(f"{path}: expected a JSON object at the top level")
    return meta


def load_npy(path: Path) -> np.ndarray:
    """An .npy array (no pickles); InputError naming the file when it cannot be read."""
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise InputError(f"{path}: cannot read ({one_line(exc)})") from None


def list_images(folder: Path) -> list[Path]:
    """Image files in ``folder`` sorted by name; hidden and non-image files (.DS_Store, .txt, .exr) skipped."""
    if not folder.is_dir():
        raise InputError(f"{folder} is missing; put the photos in {folder.name}/ beside poses_bounds.npy")
    paths = sorted(p for p in folder.iterdir()
                   if not p.name.startswith(".") and p.suffix.lower() in IMAGE_EXTS and p.is_file())
    if not paths:
        raise InputError(f"{folder} holds no images ({'/'.join(IMAGE_EXTS)})")
    return paths


def inside(root: Path, path: Path) -> bool:
    """Whether ``path``, with '..' and symlinks resolved, lies in the folder ``root`` (resolved alike)."""
    return path.resolve().is_relative_to(root.resolve())
