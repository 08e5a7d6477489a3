"""A render path's frames as a looping GIF and an H.264 MP4 beside it (imageio-ffmpeg, a dependency,
ships its own ffmpeg).

Frames are (H, W, 3) uint8 sRGB images, all of one size. Each file is replaced atomically
(radiance.files.atomic_path).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from radiance.errors import StageError
from radiance.files import atomic_path


def write_gif(path: Path | str, frames: list[np.ndarray], fps: int = 24) -> None:
    """Write ``frames`` as a GIF that loops forever, ``fps`` frames per second."""
    import imageio.v3 as iio

    with atomic_path(path) as tmp:
        iio.imwrite(tmp, np.stack(frames), extension=".gif", duration=1000 / fps, loop=0)


def write_mp4(path: Path | str, frames: list[np.ndarray], fps: int = 24) -> None:
    """Write ``frames`` as an H.264 MP4 (yuv420p, which every browser plays), ``fps`` frames per second.

    yuv420p needs an even width and height: an odd one loses its last column or row. ffmpeg reports a
    failed encode only on its log, so an empty result raises StageError.
    """
    import imageio.v3 as iio

    stack = np.stack(frames)
    h, w = stack.shape[1] // 2 * 2, stack.shape[2] // 2 * 2
    with atomic_path(path) as tmp:
        # the temporary name has no .mp4 ending, so the container is named explicitly
        iio.imwrite(tmp, stack[:, :h, :w], extension=".mp4", fps=fps, codec="libx264", macro_block_size=1,
                    pixelformat="yuv420p", output_params=["-f", "mp4"])
        if not tmp.is_file() or tmp.stat().st_size == 0:
            raise StageError(f"ffmpeg wrote no video for {path} ({len(frames)} frames of {w}x{h})")


def write_animation(path: Path | str, frames: list[np.ndarray], fps: int = 24) -> list[str]:
    """Write ``frames`` as the GIF ``path`` and the MP4 beside it (same name, .mp4). Returns the names of
    the files written."""
    path = Path(path)
    write_gif(path, frames, fps)
    mp4 = path.with_suffix(".mp4")
    write_mp4(mp4, frames, fps)
    return [path.name, mp4.name]
