"""radiance.poses.model on damaged and crafted COLMAP binaries: every one is refused with a one-line
InputError naming the file, before any allocation a declared count asks for.

The files are written here from COLMAP's documented binary layout (src/colmap/scene/reconstruction_io.cc):
little-endian, a uint64 count, then per record cameras (int32 id, int32 model, uint64 width, height,
float64 params), images (int32 id, 4 float64 qvec wxyz, 3 float64 tvec, int32 camera id, NUL-terminated
name, uint64 n, n x (float64 x, y, int64 point3D id)), points3D (uint64 id, 3 float64 xyz, 3 uint8 rgb,
float64 error, uint64 track length, track x (int32 image id, int32 point2D index)).
"""

import struct

import numpy as np
import pytest

from radiance.errors import InputError
from radiance.poses import model as colmap_model

N_IMAGES, N_POINTS = 3, 4


def cameras_bin(model_id=1, width=64, height=48, count=None) -> bytes:
    params = {0: (70.0, 32.0, 24.0), 1: (70.0, 70.0, 32.0, 24.0)}.get(model_id, (70.0, 70.0, 32.0, 24.0))
    return (struct.pack("<Q", 1 if count is None else count) + struct.pack("<iiQQ", 1, model_id, width, height)
            + struct.pack(f"<{len(params)}d", *params))


def image_record(k: int, name: bytes, qvec=(1.0, 0.0, 0.0, 0.0), n_points=None) -> bytes:
    obs = [(1.0, 2.0, p + 1) for p in range(N_POINTS)]
    head = struct.pack("<i4d3di", k + 1, *qvec, 0.1 * k, 0.0, 4.0, 1) + name + b"\0"
    return (head + struct.pack("<Q", len(obs) if n_points is None else n_points)
            + b"".join(struct.pack("<ddq", *o) for o in obs))


def images_bin(names=None, count=None, **record) -> bytes:
    names = names or [f"img_{k}.png".encode() for k in range(N_IMAGES)]
    return struct.pack("<Q", len(names) if count is None else count) + b"".join(
        image_record(k, n, **record) for k, n in enumerate(names))


def points_bin(count=None, track_len=None) -> bytes:
    out = struct.pack("<Q", N_POINTS if count is None else count)
    for p in range(N_POINTS):
        track = [(k + 1, p) for k in range(N_IMAGES)]
        out += struct.pack("<Q3d3BdQ", p + 1, 0.1 * p, -0.1 * p, 0.05 * p, 128, 128, 128, 0.5,
                           len(track) if track_len is None else track_len)
        out += b"".join(struct.pack("<ii", *t) for t in track)
    return out


def write_model(folder, cameras=None, images=None, points=None):
    folder.mkdir(exist_ok=True)
    (folder / "cameras.bin").write_bytes(cameras_bin() if cameras is None else cameras)
    (folder / "images.bin").write_bytes(images_bin() if images is None else images)
    (folder / "points3D.bin").write_bytes(points_bin() if points is None else points)
    return folder


def refused(folder, file: str, *words: str) -> str:
    with pytest.raises(InputError) as info:
        colmap_model.load_sparse_model(folder)
    msg = str(info.value)
    assert "\n" not in msg and str(folder / file) in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


def test_the_handwritten_model_reads(tmp_path):
    m = colmap_model.load_sparse_model(write_model(tmp_path / "m"))
    assert m.names == [f"img_{k}.png" for k in range(N_IMAGES)]
    np.testing.assert_allclose(m.points[2], [0.2, -0.2, 0.1])
    assert all(list(ids) == [0, 1, 2, 3] for ids in m.point_ids_per_image)
    np.testing.assert_allclose(m.cameras[1].center, [-0.1, 0.0, -4.0])  # C = -R^T t with R = I


def test_counts_larger_than_the_file_are_refused_before_allocating(tmp_path):
    huge = 2 ** 62  # np.empty(2**62) raised "array is too big" (ValueError) before
    refused(write_model(tmp_path / "p", points=points_bin(count=huge)), "points3D.bin", str(huge), "3D points")
    refused(write_model(tmp_path / "c", cameras=cameras_bin(count=huge)), "cameras.bin", "cameras")
    refused(write_model(tmp_path / "i", images=images_bin(count=huge)), "images.bin", "images")
    refused(write_model(tmp_path / "o", images=images_bin(n_points=huge)), "images.bin", "points of image img_0.png")
    refused(write_model(tmp_path / "t", points=points_bin(track_len=huge)), "points3D.bin", "track")


def test_image_name_that_is_not_utf8_is_refused(tmp_path):
    names = [b"img_0.png", b"caf\xe9.png", b"img_2.png"]  # Latin-1, not UTF-8: UnicodeDecodeError before
    refused(write_model(tmp_path / "m", images=images_bin(names)), "images.bin", "not UTF-8", "caf\\xe9")


def test_camera_model_ids_and_sizes_that_cannot_be_are_refused(tmp_path):
    for model_id in (-1, 12, 2 ** 31 - 1):
        refused(write_model(tmp_path / f"id{model_id}", cameras=cameras_bin(model_id=model_id)),
                "cameras.bin", f"unknown COLMAP camera model id {model_id}")
    refused(write_model(tmp_path / "w0", cameras=cameras_bin(width=0)), "cameras.bin", "0x48")
    refused(write_model(tmp_path / "q0", images=images_bin(qvec=(0.0, 0.0, 0.0, 0.0))), "images.bin", "no valid pose")
    refused(write_model(tmp_path / "qn", images=images_bin(qvec=(np.nan, 0.0, 0.0, 1.0))), "images.bin", "no valid pose")
    refused(write_model(tmp_path / "dup", images=images_bin([b"a.png", b"a.png", b"b.png"])), "images.bin", "twice")


def test_truncations_of_every_file_are_refused(tmp_path):
    good = {"cameras.bin": cameras_bin(), "images.bin": images_bin(), "points3D.bin": points_bin()}
    for file, data in good.items():
        d = write_model(tmp_path / file)
        for cut in sorted(set(range(0, len(data), 5)) | {len(data) - 1}):  # inside every record
            (d / file).write_bytes(data[:cut])
            refused(d, file)


def test_random_damage_gives_an_input_error_or_a_model_never_another_exception(tmp_path):
    rng = np.random.default_rng(0)
    good = {"cameras.bin": cameras_bin(), "images.bin": images_bin(), "points3D.bin": points_bin()}
    for trial in range(150):
        file = list(good)[trial % 3]
        d = tmp_path / file
        if not d.exists():
            write_model(d)
        data = bytearray(good[file])
        for pos in rng.integers(0, len(data), size=int(rng.integers(1, 4))):
            data[pos] = int(rng.integers(0, 256))
        (d / file).write_bytes(bytes(data))
        try:
            colmap_model.load_sparse_model(d)
        except InputError as exc:
            assert "\n" not in str(exc) and str(d) in str(exc)
