"""Video in (radiance.poses.video): the sharpest frame of each window is kept, written into SCENE/frames
with frames.json, and (slow) a phone-style video of the beer walk is posed like its photos.

Each test video holds a few distinct pictures, each shown for 3 frames of which only one is sharp (the
other two blurred), so the frame each window must keep is known.
"""

import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image, ImageFilter

from radiance.errors import InputError
from radiance.poses import video

from builders import BEER

REPEATS = 3  # frames per picture: one sharp, the others blurred


def sharp_position(k: int) -> int:
    """Which of picture k's REPEATS frames is the sharp one (varies, so 'the first' is no answer)."""
    return (2 * k + 1) % REPEATS


def blurred_repeats(pictures: list[Image.Image]) -> tuple[list[np.ndarray], list[int]]:
    """Each picture REPEATS times, all but one blurred: (frames (H, W, 3) uint8, index of each sharp one)."""
    frames, sharp = [], []
    for k, pic in enumerate(pictures):
        for r in range(REPEATS):
            if r == sharp_position(k):
                sharp.append(len(frames))
                frames.append(np.asarray(pic))
            else:
                frames.append(np.asarray(pic.filter(ImageFilter.GaussianBlur(2 + r))))
    return frames, sharp


def write_video(path, frames, fps=24):
    import imageio.v3 as iio

    iio.imwrite(path, np.stack(frames), extension=".mp4", fps=fps, codec="libx264", quality=9,
                macro_block_size=1, pixelformat="yuv420p")


def checkerboards(n: int, size=(96, 64)) -> list[Image.Image]:
    """n textured pictures (W, H = size) that differ from each other: random blocks, seeded by k."""
    out = []
    for k in range(n):
        blocks = np.random.default_rng(k).integers(0, 255, (size[1] // 8, size[0] // 8, 3), dtype=np.uint8)
        out.append(Image.fromarray(blocks).resize(size, Image.NEAREST))
    return out


def test_sharpest_frame_of_each_window_is_kept():
    frames, sharp = blurred_repeats(checkerboards(6))
    scores = np.array([video.laplacian_variance(np.asarray(Image.fromarray(f).convert("L"))) for f in frames])
    assert video.sharpest_per_window(scores, 6) == sharp
    assert video.window_bounds(18, 6) == [(3 * k, 3 * k + 3) for k in range(6)]
    assert video.window_bounds(7, 3) == [(0, 2), (2, 4), (4, 7)]  # uneven counts: every frame in one window
    assert video.window_bounds(4, 80) == [(k, k + 1) for k in range(4)]  # fewer frames than windows: all kept
    # a flat picture has no Laplacian; a one-pixel spike of height 1 gives a known variance
    assert video.laplacian_variance(np.full((9, 9), 0.5)) == 0.0
    spike = np.zeros((5, 5))
    spike[2, 2] = 1.0
    # interior 3x3 Laplacian: -4 at the centre, +1 at its 4 neighbours, 0 at the corners: mean 0, var 20/9
    assert video.laplacian_variance(spike) == pytest.approx(20 / 9)


def test_video_frames_are_written_into_scene_with_their_index(tmp_path):
    frames, sharp = blurred_repeats(checkerboards(8))
    clip = tmp_path / "in" / "clip.mp4"
    clip.parent.mkdir()
    write_video(clip, frames)
    before = hashlib.sha1(clip.read_bytes()).hexdigest()
    scene = tmp_path / "scene"
    got = video.frames_from_video(clip, scene, 8)
    assert got.indices == tuple(sharp) and got.total == len(frames)
    assert got.folder == scene / "frames" and sorted(p.name for p in clip.parent.iterdir()) == ["clip.mp4"]
    index = json.loads((scene / "frames" / "frames.json").read_text())
    assert [f["index"] for f in index["frames"]] == sharp
    assert [f["time_s"] for f in index["frames"]] == pytest.approx([i / 24 for i in sharp], abs=1e-3)
    assert sorted(p.name for p in (scene / "frames").glob("*.jpg")) == list(got.names)
    with Image.open(scene / "frames" / got.names[0]) as im:
        assert im.size == (96, 64)
    assert f"kept 8 of {len(frames)} frames" in got.line()
    assert video.frames_from_video(clip, scene, 8).reused  # unchanged video and N: the frames are kept
    assert not video.frames_from_video(clip, scene, 4).reused
    assert hashlib.sha1(clip.read_bytes()).hexdigest() == before  # the input is only read


def test_video_refusals_are_one_line(tmp_path):
    fake = tmp_path / "fake.mp4"
    fake.write_bytes(b"not a video at all")
    with pytest.raises(InputError, match="not a video ffmpeg can read"):
        video.frames_from_video(fake, tmp_path / "s1", 80)
    clip = tmp_path / "clip.mp4"
    write_video(clip, [np.asarray(p) for p in checkerboards(3)])
    with pytest.raises(InputError, match="only 3 frames"):
        video.frames_from_video(clip, tmp_path / "s2", 80)
    theirs = tmp_path / "s3" / "frames"
    theirs.mkdir(parents=True)
    with pytest.raises(InputError, match="radiance did not write it"):
        video.frames_from_video(clip, tmp_path / "s3", 80)
    assert not (tmp_path / "s1").exists() and not (tmp_path / "s2").exists()
    inside = tmp_path / "s4" / "colmap" / "clip.mp4"  # where radiance would delete it
    inside.parent.mkdir(parents=True)
    inside.write_bytes(clip.read_bytes())
    with pytest.raises(InputError, match="which radiance rewrites"):
        video.frames_from_video(inside, tmp_path / "s4", 80)
    beside = tmp_path / "s5" / "clip.mp4"  # SCENE holding only the video is fine: its frames go beside it
    beside.parent.mkdir()
    write_video(beside, [np.asarray(p) for p in checkerboards(6)])
    assert video.frames_from_video(beside, tmp_path / "s5", 80).total == 6
    assert sorted(p.name for p in (tmp_path / "s5").iterdir()) == ["clip.mp4", "colmap", "frames"]
    from radiance.poses import check_scene  # what `radiance run` checks before any stage

    assert check_scene(clip, tmp_path / "s6") is False and not (tmp_path / "s6").exists()
    with pytest.raises(InputError, match="radiance did not write it"):
        check_scene(clip, tmp_path / "s3")
    (tmp_path / "notes.txt").write_text("x")
    from radiance.poses import list_photo_files

    with pytest.raises(InputError, match="neither a folder of photos nor a video"):
        list_photo_files(tmp_path / "notes.txt")


@pytest.mark.slow
@pytest.mark.colmap
@pytest.mark.skipif(not BEER.is_dir(), reason="beer photos not available")
def test_video_of_the_walk_is_posed(tmp_path):
    # 24 frames of the walk (every other one, 360x640), each shown 3 times with blur on the repeats
    pictures = []
    for i in range(0, 48, 2):
        with Image.open(BEER / f"{i:04d}.jpg") as im:
            pictures.append(im.convert("RGB").resize((360, 640), Image.LANCZOS))
    frames, sharp = blurred_repeats(pictures)
    clip = tmp_path / "clip.mp4"
    write_video(clip, frames, fps=30)
    scene = tmp_path / "scene"
    proc = subprocess.run([sys.executable, "-m", "radiance.cli", "poses", str(clip), "--out", str(scene),
                           "--video-frames", "24"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"kept 24 of {len(frames)} frames" in proc.stdout
    index = json.loads((scene / "frames" / "frames.json").read_text())
    assert [f["index"] for f in index["frames"]] == sharp
    assert "registered:     24 of 24" in proc.stdout
    names = sorted(p.name for p in (scene / "images").iterdir())
    assert names == [f"frame_{i:06d}.jpg" for i in sharp]
    assert np.load(scene / "poses_bounds.npy", allow_pickle=False).shape == (24, 17)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4", "scene"]  # nothing beside the video
