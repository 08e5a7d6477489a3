"""Tiny dataset folders of every format, written from known cameras and pixels, for the tests in tests/data.

A helper module, not a test module: test modules import these builders (never each other).
"""

from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

import numpy as np
import PIL.Image  # before pycolmap (the other order aborts the next PNG write)
import pytest

from radiance import camera
from radiance.camera import Camera

W, H = 17, 13  # odd on purpose: downscaling must crop


def make_cameras(n: int, w: int = W, h: int = H, f: float = 15.0, per_image: bool = False) -> list[Camera]:
    """``n`` cameras on an orbit around the origin; per_image varies fx and the principal point."""
    poses = camera.orbit_poses((0.0, 0.0, 0.0), 4.0, 20.0, n)
    return [Camera(p, f + (i if per_image else 0), f + (2 * i if per_image else 0),
                   w / 2 + (0.25 * i if per_image else 0), h / 2, w, h) for i, p in enumerate(poses)]


def pixels(i: int, w: int = W, h: int = H, channels: int = 3) -> np.ndarray:
    """(h, w, channels) uint8 test image number ``i``."""
    return np.random.default_rng(i).integers(0, 256, (h, w, channels), dtype=np.uint8)


def write_png(path: Path, arr: np.ndarray, **kwargs) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    PIL.Image.fromarray(arr).save(path, **kwargs)


def write_png16(path: Path, samples: np.ndarray) -> None:
    """A 16-bit PNG of (H, W) gray, (H, W, 2) gray + alpha, (H, W, 3) RGB or (H, W, 4) RGBA uint16 samples.

    Pillow cannot write 16-bit colour PNGs, so this writes the chunks itself. Rows alternate between the
    Sub and Up filters, so a reader must undo both with the right bytes per pixel.
    """
    data = np.asarray(samples, dtype=">u2")
    h, w = data.shape[:2]
    channels = 1 if data.ndim == 2 else data.shape[2]
    rows = data.reshape(h, -1).view(np.uint8).astype(np.int16)
    bpp = 2 * channels
    raw = b""
    for y in range(h):
        if y % 2 == 0:  # Sub: each byte minus the byte one pixel to its left
            left = np.concatenate([np.zeros(bpp, np.int16), rows[y, :-bpp]])
            raw += b"\x01" + ((rows[y] - left) % 256).astype(np.uint8).tobytes()
        else:  # Up: each byte minus the byte above it
            raw += b"\x02" + ((rows[y] - rows[y - 1]) % 256).astype(np.uint8).tobytes()

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    colour_type = {1: 0, 2: 4, 3: 2, 4: 6}[channels]
    header = struct.pack(">IIBBBBB", w, h, 16, colour_type, 0, 0, 0)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw))
                     + chunk(b"IEND", b""))


def make_llff(root: Path, n: int = 10, w: int = W, h: int = H) -> list[Camera]:
    """LLFF folder: images/NNN.png + poses_bounds.npy (near = 1 + i / 10, far = 6 + i); returns the cameras."""
    cams = make_cameras(n, w, h)
    for i in range(n):
        write_png(root / "images" / f"{i:03d}.png", pixels(i, w, h))
    rows = [camera.to_llff_row(c, 1 + i / 10, 6 + i) for i, c in enumerate(cams)]
    np.save(root / "poses_bounds.npy", np.stack(rows), allow_pickle=False)
    return cams


def make_instant_ngp(root: Path, n: int = 9) -> list[Camera]:
    """One transforms.json with per-frame intrinsics (and k1 = 0: no distortion), frames in shuffled order."""
    cams = make_cameras(n, per_image=True)
    for i in range(n):
        write_png(root / "rgb" / f"f{i}.png", pixels(i))
    meta = camera.to_transforms(cams, [f"rgb/f{i}.png" for i in range(n)])
    meta["k1"] = 0.0
    meta["frames"] = meta["frames"][::-1]
    (root / "transforms.json").write_text(json.dumps(meta))
    return cams


def make_synth(root: Path, n_train: int = 5, n_test: int = 3) -> tuple[list[Camera], list[str]]:
    """A `radiance synth` folder: manifest.json, images/*.png (+ .exr), transforms.json, poses_bounds.npy."""
    n = n_train + n_test
    cams = make_cameras(n)
    names = [f"r_{i:03d}" for i in range(n)]  # already name-sorted
    for i, name in enumerate(names):
        write_png(root / "images" / f"{name}.png", pixels(i))
        (root / "images" / f"{name}.exr").write_bytes(b"not read")
    manifest = {"scene": "test", "rig": "orbit", "seed": 0, "width": W, "height": H,
                "bbox": [[-1, -1, -0.5], [1, 1, 0.5]], "background": [1, 1, 1],
                "train": names[n_test:], "test": names[:n_test]}
    (root / "manifest.json").write_text(json.dumps(manifest))
    meta = camera.to_transforms(cams, [f"images/{m}.png" for m in names])
    (root / "transforms.json").write_text(json.dumps(meta))
    rows = np.stack([camera.to_llff_row(c, 2.0, 6.0 + i) for i, c in enumerate(cams)])
    np.save(root / "poses_bounds.npy", rows, allow_pickle=False)
    return cams, names


def make_colmap(root: Path, n: int = 9, model: str = "PINHOLE", sparse: str = "sparse/0",
                name: str = "{i:03d}.png") -> list[Camera]:
    """A COLMAP folder written by pycolmap: images/ + one camera + n posed images, each seeing 5 points.

    name: the image names' pattern, relative to images/.
    """
    import pycolmap  # lazily, after PIL (see the import at the top)

    cams = make_cameras(n)
    rec = pycolmap.Reconstruction()
    params = {"PINHOLE": [15.0, 15.0, W / 2, H / 2], "SIMPLE_RADIAL": [15.0, W / 2, H / 2, 0.1]}[model]
    rec.add_camera_with_trivial_rig(pycolmap.Camera(model=model, width=W, height=H, params=params, camera_id=1))
    points = np.random.default_rng(0).uniform(-0.5, 0.5, (5, 3))
    pids = [rec.add_point3D(p, pycolmap.Track()) for p in points]
    for i, cam in enumerate(cams):
        r, t = camera.to_colmap(cam)
        uv = np.stack(camera.project(cam, points)[:2], axis=1)
        image = pycolmap.Image(name=name.format(i=i), keypoints=uv, camera_id=1, image_id=i + 1)
        rec.add_image_with_trivial_frame(image, pycolmap.Rigid3d(pycolmap.Rotation3d(r), t))
        for k, pid in enumerate(pids):
            rec.add_observation(pid, pycolmap.TrackElement(i + 1, k))
        write_png(root / "images" / name.format(i=i), pixels(i))
    (root / sparse).mkdir(parents=True)
    rec.write(str(root / sparse))
    write_png(root / "images" / "unregistered.png", pixels(99))  # in images/ but not in the model: ignored
    return cams


def assert_same_cameras(got, want) -> None:
    assert len(got) == len(want)
    for g, c in zip(got, want):
        np.testing.assert_allclose(g.world_from_cam, c.world_from_cam, atol=1e-9)
        assert (g.fx, g.fy, g.cx, g.cy) == pytest.approx((c.fx, c.fy, c.cx, c.cy))
        assert (g.width, g.height) == (c.width, c.height)
