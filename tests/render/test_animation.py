"""radiance.render.video: the GIF loops with every frame; the MP4 (where imageio-ffmpeg is installed) decodes
to the frames, an odd size cropped to even."""

import imageio.v3 as iio
import numpy as np
from PIL import Image

from radiance.render import video


def frames(n: int, h: int, w: int) -> list[np.ndarray]:
    """n flat-colour (h, w, 3) uint8 frames, each brighter than the last."""
    return [np.full((h, w, 3), 40 * k + 20, dtype=np.uint8) for k in range(n)]


def test_gif_loops_and_holds_every_frame(tmp_path):
    video.write_gif(tmp_path / "a.gif", frames(3, 6, 8), fps=10)
    back = iio.imread(tmp_path / "a.gif", index=None)
    assert back.shape[:3] == (3, 6, 8)
    assert [int(f[0, 0, 0]) for f in back] == [20, 60, 100]
    with Image.open(tmp_path / "a.gif") as im:
        assert im.info["loop"] == 0 and im.info["duration"] == 100
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]


def test_animation_writes_an_mp4_beside_the_gif(tmp_path):
    names = video.write_animation(tmp_path / "orbit.gif", frames(4, 9, 11))
    assert names == ["orbit.gif", "orbit.mp4"]
    back = iio.imread(tmp_path / "orbit.mp4", index=None, extension=".mp4")
    assert back.shape[:3] == (4, 8, 10)  # yuv420p: odd sizes lose a row and a column
    np.testing.assert_allclose([f.mean() for f in back], [20, 60, 100, 140], atol=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["orbit.gif", "orbit.mp4"]
