"""Video in: the frames of a phone video as the photos of a walk (``radiance poses clip.mp4 --out SCENE``).

The video is cut into N even windows of consecutive frames (``PosesOptions.video_frames``, 80 by default)
and the sharpest frame of each is kept: sharpness is the variance of the Laplacian of a grey copy whose
longest side is SCORE_SIZE pixels (motion blur and defocus flatten the Laplacian). The frames kept are
written as JPEGs into SCENE/frames/ (radiance's own folder: never beside the video, which is only read),
with SCENE/frames/frames.json listing each kept frame's index and timestamp; the photo path then runs on
that folder. A rerun on the same video (path, size, modification time) and N reuses the frames.

Frames come from imageio-ffmpeg (a dependency that ships its own ffmpeg), upright: ffmpeg applies the
rotation a phone records. Timestamps are index / the video's average frame rate.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
import PIL.Image

from radiance.errors import InputError
from radiance.files import atomic_path, write_text
from radiance.poses.photos import MIN_PHOTOS, VIDEO_EXTS, list_photo_files
from radiance.poses.progress import StageBar, say
from radiance.poses.scene_folder import FRAMES, FRAMES_INDEX, check_scene, claim

SCORE_SIZE = 320  # longest side (px) of the grey copy sharpness is measured on
JPEG_QUALITY = 95


@dataclass(frozen=True)
class VideoFrames:
    """The frames kept of ``video``: in ``folder`` (SCENE/frames), their names, indices among the
    ``total`` decoded frames and timestamps (s); ``reused``: an earlier run's frames were kept."""

    video: Path
    folder: Path
    total: int
    names: tuple[str, ...]
    indices: tuple[int, ...]
    times_s: tuple[float, ...]
    reused: bool = False

    def line(self) -> str:
        """The summary line: how many of how many, and where they are listed."""
        return (f"kept {len(self.names)} of {self.total} frames of {self.video} (the sharpest of each "
                f"window), listed in {self.folder / FRAMES_INDEX.name}")


def is_video(path) -> bool:
    """Whether ``path`` is a file with a video's extension."""
    return Path(path).is_file() and Path(path).suffix.lower() in VIDEO_EXTS


def input_files(path) -> list[Path]:
    """The files a poses run of ``path`` reads: the video itself, or the photos of a folder (InputError
    for a missing or empty folder, as ``list_photo_files``)."""
    return [Path(path)] if is_video(path) else list_photo_files(path)[0]


def laplacian_variance(grey: np.ndarray) -> float:
    """Variance of the 4-neighbour Laplacian of ``grey`` ((H, W), any range) over its interior pixels."""
    g = np.asarray(grey, dtype=np.float32)
    lap = g[:-2, 1:-1] + g[2:, 1:-1] + g[1:-1, :-2] + g[1:-1, 2:] - 4.0 * g[1:-1, 1:-1]
    return float(lap.var())


def window_bounds(n_frames: int, n_windows: int) -> list[tuple[int, int]]:
    """(start, stop) frame ranges of ``min(n_windows, n_frames)`` even windows covering 0..n_frames-1."""
    k = min(n_windows, n_frames)
    edges = [i * n_frames // k for i in range(k + 1)]
    return list(zip(edges[:-1], edges[1:]))


def sharpest_per_window(scores: np.ndarray, n_windows: int) -> list[int]:
    """Index of the highest score (the first on a tie) in each of ``n_windows`` even windows of the
    (n_frames,) ``scores``."""
    return [start + int(np.argmax(scores[start:stop])) for start, stop in window_bounds(len(scores), n_windows)]


def frames_from_video(video: Path, scene: Path, n_windows: int, force: bool = False) -> VideoFrames:
    """The sharpest frame of each of ``n_windows`` windows of ``video``, written into SCENE/frames (or an
    earlier run's, when the video and ``n_windows`` are unchanged and ``force`` is off).

    Checks first (before anything is written): InputError when SCENE may not be written, when
    SCENE/frames is someone else's (``scene_folder.check_scene``), or when the video cannot be decoded or
    has under MIN_PHOTOS frames."""
    check_scene(video, scene)
    folder = scene / FRAMES
    source = {"video": str(video.resolve()), "bytes": video.stat().st_size, "mtime_ns": video.stat().st_mtime_ns,
              "windows": n_windows}
    earlier = _read_index(folder)
    if not force and earlier and {k: earlier.get(k) for k in source} == source and all(
            (folder / f["name"]).is_file() for f in earlier["frames"]):
        return _as_frames(video, folder, earlier, reused=True)
    scores, fps = score_frames(video)  # decoding checks the video before SCENE is claimed
    if len(scores) < MIN_PHOTOS:
        raise InputError(f"{video} has only {len(scores)} frames; structure-from-motion needs at least {MIN_PHOTOS}")
    kept = sharpest_per_window(scores, n_windows)
    index = {**source, "fps": fps, "total": len(scores),
             "frames": [{"name": f"frame_{i:06d}.jpg", "index": i, "time_s": round(i / fps, 4) if fps else None}
                        for i in kept]}
    claim(scene)
    _write_frames(video, index, folder)
    frames = _as_frames(video, folder, index)
    say(f"video: {frames.line()}")
    return frames


def score_frames(video: Path) -> tuple[np.ndarray, float]:
    """(n_frames,) float64 sharpness of every frame of ``video`` (``laplacian_variance`` of a grey copy,
    longest side SCORE_SIZE), and its frame rate (0 when unknown)."""
    scale = f"scale=w={SCORE_SIZE}:h={SCORE_SIZE}:force_original_aspect_ratio=decrease"
    meta, frames = _decode(video, grey=True, output_params=["-vf", scale])
    estimate = max(1, round(meta.get("fps", 0) * meta.get("duration", 0)))
    scores = []
    with StageBar(estimate, "video") as bar:
        for frame in frames:
            scores.append(laplacian_variance(frame))
            bar.total = max(bar.total, len(scores))
            bar.n = len(scores)
            bar.refresh()
    return np.array(scores), float(meta.get("fps", 0.0))


def _decode(video: Path, grey: bool = False, output_params=None) -> tuple[dict, Iterator[np.ndarray]]:
    """imageio-ffmpeg's header of ``video`` and a generator of its frames, (H, W) or (H, W, 3) uint8;
    InputError when ffmpeg cannot read it."""
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(video), pix_fmt="gray" if grey else "rgb24",
                                     bits_per_pixel=8 if grey else 24, output_params=output_params or [])
    try:
        meta = next(gen)
    except (OSError, RuntimeError, StopIteration) as exc:
        gen.close()
        why = next((ln.strip() for ln in str(exc).splitlines() if ln.strip() and "===" not in ln), "no frames")
        raise InputError(f"{video} is not a video ffmpeg can read ({why[:160]}); pass an MP4/MOV file or a "
                         f"folder of photos") from None
    w, h = meta["size"]
    return meta, _frames(video, gen, (h, w) if grey else (h, w, 3))


def _frames(video: Path, gen, shape: tuple[int, ...]) -> Iterator[np.ndarray]:
    """The raw frames of imageio-ffmpeg's ``gen`` as ``shape`` uint8 arrays; ffmpeg stops with it."""
    k = 0
    try:
        for k, raw in enumerate(gen):
            yield np.frombuffer(raw, np.uint8).reshape(shape)
    except (OSError, RuntimeError) as exc:
        raise InputError(f"{video}: ffmpeg stopped at frame {k} ({str(exc).splitlines()[0][:160]}); re-encode it "
                         f"(ffmpeg -i IN -c:v libx264 OUT.mp4) and run again") from None
    finally:
        gen.close()


def _write_frames(video: Path, index: dict, folder: Path) -> None:
    """Decode ``video`` again and write the frames ``index`` lists, plus ``index`` itself, as ``folder``
    (built under a temporary name, then renamed into place; an earlier run's folder is replaced)."""
    wanted = {f["index"]: f["name"] for f in index["frames"]}
    if folder.is_dir():
        shutil.rmtree(folder)  # an earlier run's frames: check_scene refused any SCENE/frames not ours
    folder.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder) as tmp:
        tmp.mkdir()
        _, frames = _decode(video)
        last = max(wanted)
        for i, frame in enumerate(frames):
            if i in wanted:
                PIL.Image.fromarray(frame).save(tmp / wanted[i], quality=JPEG_QUALITY)
            if i >= last:
                frames.close()  # stops ffmpeg: the frames after the last one kept are not needed
                break
        missing = sorted(set(wanted) - {i for i in wanted if (tmp / wanted[i]).is_file()})
        if missing:
            raise InputError(f"{video} gave fewer frames on a second read (frame {missing[0]} is missing); "
                             f"re-encode it (ffmpeg -i IN -c:v libx264 OUT.mp4) and run again")
        write_text(tmp / FRAMES_INDEX.name, json.dumps(index, indent=1))


def _read_index(folder: Path) -> dict | None:
    """SCENE/frames/frames.json when it is radiance's (a dict with a frame list), else None."""
    try:
        index = json.loads((folder / FRAMES_INDEX.name).read_text())
    except (OSError, ValueError):
        return None
    return index if isinstance(index, dict) and isinstance(index.get("frames"), list) else None


def _as_frames(video: Path, folder: Path, index: dict, reused: bool = False) -> VideoFrames:
    frames = index["frames"]
    return VideoFrames(video, folder, int(index["total"]), tuple(f["name"] for f in frames),
                       tuple(int(f["index"]) for f in frames), tuple(f["time_s"] for f in frames), reused)
