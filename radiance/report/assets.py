"""The report's image folder (OUT_files/): files saved or copied into it, and the widths they are shown at."""

from __future__ import annotations

import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np

from radiance.files import os_error
from radiance.report import figures
from radiance.report.page import Image


class Assets:
    """The report's image folder: ``folder`` on disk, linked from the page as ``prefix/<name>``.

    ``names`` lists every file written into it, in the order written. A write that fails (full disk,
    permissions) is a one-line InputError naming the file at ``final``, where the folder ends up.
    """

    def __init__(self, folder: Path, prefix: str, final: Path | None = None):
        self.folder, self.prefix, self.final = folder, prefix, final or folder
        self.copied: dict[Path, str] = {}  # source file -> its name here: each file is copied once
        self.names: list[str] = []
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise os_error(exc, self.final) from None

    @contextmanager
    def _writing(self, name: str) -> Iterator[Path]:
        """The path to write ``name`` to; its OSError becomes the one-line InputError."""
        try:
            yield self.folder / name
        except OSError as exc:
            raise os_error(exc, self.final / name) from None

    def _linked(self, name: str, alt: str, width: int | None) -> Image:
        self.names.append(name)
        return Image(f"{self.prefix}/{name}", alt, width)

    def png(self, name: str, pixels: np.ndarray, alt: str, width: int | None = None) -> Image:
        """Save (H, W, 3) uint8 pixels as ``name``."""
        from PIL import Image as PILImage

        with self._writing(name) as path:
            PILImage.fromarray(pixels).save(path)
        return self._linked(name, alt, width)

    def copy(self, name: str, src: Path, alt: str, width: int | None = None) -> Image:
        """Copy file ``src`` in as ``name`` (or reuse its earlier copy)."""
        key = Path(src).resolve()
        if key in self.copied:
            return Image(f"{self.prefix}/{self.copied[key]}", alt, width)
        with self._writing(name) as path:
            shutil.copyfile(src, path)
        self.copied[key] = name
        return self._linked(name, alt, width)

    def figure(self, name: str, fig, alt: str, width: int | None = None) -> Image:
        """Save a matplotlib Figure as PNG."""
        with self._writing(name) as path:
            figures.save(fig, path)
        return self._linked(name, alt, width)


def uint8(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 pixels of a float image in [0, 1] (values outside are clipped)."""
    return np.round(np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def fit_width(path: Path, max_w: int = 320, max_h: int = 360) -> int:
    """Display width (px) that fits an image file into max_w x max_h, keeping its aspect ratio."""
    from PIL import Image as PILImage

    with PILImage.open(path) as im:
        w, h = im.size
    return max(1, round(min(max_w, max_h * w / h)))


def display_width(path: Path) -> int:
    """Display width (px) of a figure: plots as they are, small renders enlarged up to 4x (to 640 x 360)."""
    from PIL import Image as PILImage

    with PILImage.open(path) as im:
        w, h = im.size
    return w if w >= 400 else round(w * max(1.0, min(4.0, 640 / w, 360 / h)))
