"""Reading a finished COLMAP model, and the pose math ``radiance poses`` does on it.

``read_sparse_model`` / ``load_sparse_model`` are pure Python + numpy: they parse COLMAP's binary
``cameras.bin`` / ``images.bin`` / ``points3D.bin`` themselves, so loaders never import pycolmap. COLMAP
stores ``cam_from_world`` (x_cam = R @ x_world + t, OpenCV camera axes); ``camera.from_colmap`` turns that
into a Camera, and this is the only place the conversion happens.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from radiance.camera import Camera, from_colmap, to_llff_row
from radiance.errors import InputError

# COLMAP camera model ids (src/colmap/sensor/models.h) of the pinhole models a Camera holds exactly.
SIMPLE_PINHOLE, PINHOLE = 0, 1
MODEL_NAMES = {0: "SIMPLE_PINHOLE", 1: "PINHOLE", 2: "SIMPLE_RADIAL", 3: "RADIAL", 4: "OPENCV",
               5: "OPENCV_FISHEYE", 6: "FULL_OPENCV", 7: "FOV", 8: "SIMPLE_RADIAL_FISHEYE",
               9: "RADIAL_FISHEYE", 10: "THIN_PRISM_FISHEYE", 11: "RAD_TAN_THIN_PRISM_FISHEYE"}
NUM_PARAMS = {0: 3, 1: 4, 2: 4, 3: 5, 4: 8, 5: 8, 6: 12, 7: 5, 8: 4, 9: 5, 10: 12, 11: 16}


# ---------------------------------------------------------------- reading a sparse model

@dataclass(frozen=True)
class SparseModel:
    """A COLMAP sparse model, sorted by image name.

    names: (N,) image names; cameras: (N,) pinhole Camera (OpenCV axes, world units) in that order.
    points: (P, 3) float64 world points; point_errors: (P,) float64 reprojection error (pixels).
    point_ids_per_image: (N,) int64 arrays of row indices into ``points`` that each image observes.
    """

    names: list[str]
    cameras: list[Camera]
    points: np.ndarray
    point_errors: np.ndarray
    point_ids_per_image: list[np.ndarray]


REWRITE = "re-run `radiance poses --force` to rewrite it"
# least bytes one record takes in each file: what a declared count is checked against before allocating
CAMERA_BYTES = 4 + 4 + 8 + 8 + 8 * min(NUM_PARAMS.values())
IMAGE_BYTES = 4 + 7 * 8 + 4 + 1 + 8  # id, qvec, tvec, camera id, empty name, point count
POINT2D_BYTES = 8 + 8 + 8
POINT3D_BYTES = 8 + 3 * 8 + 3 + 8 + 8  # id, xyz, rgb, error, track length
TRACK_BYTES = 4 + 4


class _Reader:
    """Little-endian cursor over a COLMAP .bin file's bytes; every read is checked against the file's
    size, so a damaged or crafted file gives a one-line InputError, never a huge allocation."""

    def __init__(self, path: Path):
        try:
            self.path, self.data, self.pos = path, path.read_bytes(), 0
        except OSError as exc:
            raise InputError(f"cannot read {path} ({exc.strerror or exc})") from None

    def damaged(self, what: str) -> InputError:
        return InputError(f"{self.path} is damaged ({what}); {REWRITE}")

    def truncated(self) -> InputError:
        return InputError(f"{self.path} is truncated (at byte {self.pos} of {len(self.data)}); {REWRITE}")

    def take(self, fmt: str):
        size = struct.calcsize("<" + fmt)
        if self.pos + size > len(self.data):
            raise self.truncated()
        out = struct.unpack_from("<" + fmt, self.data, self.pos)
        self.pos += size
        return out

    def count(self, record_bytes: int, what: str) -> int:
        """A uint64 count of records of at least ``record_bytes`` bytes each, refused when the rest of
        the file cannot hold that many."""
        (n,) = self.take("Q")
        room = (len(self.data) - self.pos) // record_bytes
        if n > room:
            raise self.damaged(f"it declares {n} {what} at byte {self.pos - 8}; the rest of the file holds at "
                               f"most {room}")
        return n

    def array(self, dtype, count: int) -> np.ndarray:
        dt = np.dtype(dtype)
        end = self.pos + dt.itemsize * count
        if end > len(self.data):
            raise self.truncated()
        out = np.frombuffer(self.data, dtype=dt, count=count, offset=self.pos)
        self.pos = end
        return out

    def skip(self, n_bytes: int) -> None:
        if self.pos + n_bytes > len(self.data):
            raise self.truncated()
        self.pos += n_bytes

    def cstring(self) -> str:
        """A NUL-terminated UTF-8 string (an image name)."""
        end = self.data.find(b"\0", self.pos)
        if end < 0:
            raise self.truncated()
        raw = self.data[self.pos:end]
        try:
            out = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise self.damaged(f"the image name at byte {self.pos}, {raw[:40]!r}, is not UTF-8; if the photo "
                               f"is really named so, rename it") from None
        self.pos = end + 1
        return out


def _read_cameras_bin(path: Path) -> dict[int, tuple[int, int, int, np.ndarray]]:
    """camera_id -> (model_id, width, height, params) from cameras.bin."""
    r = _Reader(path)
    out = {}
    for _ in range(r.count(CAMERA_BYTES, "cameras")):
        cam_id, model_id, w, h = r.take("iiQQ")
        if model_id not in NUM_PARAMS:
            raise InputError(f"{path}: unknown COLMAP camera model id {model_id}; {REWRITE}")
        params = r.array("<f8", NUM_PARAMS[model_id]).copy()
        if not (1 <= w < 1 << 31 and 1 <= h < 1 << 31) or not np.isfinite(params).all():
            raise r.damaged(f"camera {cam_id} is {w}x{h} pixels with parameters {params.tolist()}")
        out[cam_id] = (model_id, w, h, params)
    return out


def _read_images_bin(path: Path) -> list[tuple[str, int, np.ndarray, np.ndarray, np.ndarray]]:
    """(name, camera_id, qvec wxyz (4,), tvec (3,), observed point3D ids (K,) int64) per image."""
    r = _Reader(path)
    out = []
    rec = np.dtype([("x", "<f8"), ("y", "<f8"), ("id", "<i8")])
    for _ in range(r.count(IMAGE_BYTES, "images")):
        _, qw, qx, qy, qz, tx, ty, tz, cam_id = r.take("i7di")
        name = r.cstring()
        q, t = np.array([qw, qx, qy, qz]), np.array([tx, ty, tz])
        if not (np.isfinite(t).all() and np.isfinite(q).all() and 1e-6 < np.abs(q).max() < 1e6):
            raise r.damaged(f"image {name} has no valid pose (rotation {q.tolist()}, translation {t.tolist()})")
        ids = r.array(rec, r.count(POINT2D_BYTES, f"points of image {name}"))["id"]
        out.append((name, cam_id, q, t, ids[ids >= 0].copy()))
    return out


def _read_points_bin(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(point ids (P,) uint64, xyz (P, 3) float64, errors (P,) float64) from points3D.bin."""
    r = _Reader(path)
    n = r.count(POINT3D_BYTES, "3D points")
    ids, xyz, err = np.empty(n, np.uint64), np.empty((n, 3)), np.empty(n)
    for i in range(n):
        pid, x, y, z, _, _, _, e, track_len = r.take("Q3d3BdQ")
        ids[i], xyz[i], err[i] = pid, (x, y, z), e
        if track_len > (len(r.data) - r.pos) // TRACK_BYTES:
            raise r.damaged(f"3D point {pid} declares a track of {track_len} observations")
        r.skip(TRACK_BYTES * track_len)  # (image_id int32, point2D_idx int32) per observation
    if not np.isfinite(xyz).all():
        raise r.damaged("a 3D point is not finite")
    return ids, xyz, err


def quat_to_rotation(q_wxyz: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of a unit quaternion given as (w, x, y, z), COLMAP's order."""
    w, x, y, z = np.asarray(q_wxyz, dtype=np.float64) / np.linalg.norm(q_wxyz)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _model_dir(sparse_dir) -> Path:
    """The folder holding cameras.bin: ``sparse_dir`` itself, or its ``0/`` (SCENE/sparse -> sparse/0)."""
    d = Path(sparse_dir)
    for cand in (d, d / "0", d / "sparse" / "0"):
        if all((cand / f).is_file() for f in ("cameras.bin", "images.bin", "points3D.bin")):
            return cand
    raise InputError(f"{d} holds no COLMAP model (cameras.bin, images.bin, points3D.bin); "
                     f"make one with `radiance poses PHOTOS --out SCENE`")


def load_sparse_model(sparse_dir) -> SparseModel:
    """Everything ``poses_bounds`` needs from a COLMAP binary model; see SparseModel for shapes.

    Only pinhole cameras (PINHOLE, SIMPLE_PINHOLE: what undistortion writes) are accepted; any other
    model raises InputError naming the file and the fix.
    """
    d = _model_dir(sparse_dir)
    cams = _read_cameras_bin(d / "cameras.bin")
    images = sorted(_read_images_bin(d / "images.bin"), key=lambda im: im[0])
    pids, xyz, err = _read_points_bin(d / "points3D.bin")
    row_of = {int(p): i for i, p in enumerate(pids)}
    names, cameras, per_image = [], [], []
    for k, (name, cam_id, q, t, ids) in enumerate(images):
        if cam_id not in cams:
            raise InputError(f"{d / 'images.bin'}: image {name} refers to missing camera {cam_id}; {REWRITE}")
        if k and images[k - 1][0] == name:
            raise InputError(f"{d / 'images.bin'} names image {name} twice; {REWRITE}")
        model_id, w, h, p = cams[cam_id]
        if model_id == SIMPLE_PINHOLE:
            fx = fy = p[0]
            cx, cy = p[1], p[2]
        elif model_id == PINHOLE:
            fx, fy, cx, cy = p
        else:
            raise InputError(f"{d / 'cameras.bin'} has a {MODEL_NAMES[model_id]} camera (lens distortion); "
                             f"undistort it first: `radiance poses PHOTOS --out SCENE` writes PINHOLE cameras")
        if not (fx > 0 and fy > 0):
            raise InputError(f"{d / 'cameras.bin'}: camera {cam_id} has focal length {fx}, {fy}; {REWRITE}")
        names.append(name)
        cameras.append(from_colmap(quat_to_rotation(q), t, fx, fy, cx, cy, w, h))
        per_image.append(np.unique(np.array([row_of[int(i)] for i in ids if int(i) in row_of], dtype=np.int64)))
    return SparseModel(names, cameras, xyz, err, per_image)


def image_poses(sparse_dir) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Image name -> ((3, 3) cam_from_world rotation, (3,) camera centre) of a COLMAP binary model, whatever
    its cameras (the mapper's, with their distortion, too)."""
    out = {}
    for name, _, q, t, _ in _read_images_bin(_model_dir(sparse_dir) / "images.bin"):
        r = quat_to_rotation(q)
        out[name] = (r, -r.T @ np.asarray(t, dtype=np.float64))
    return out


def read_sparse_model(sparse_dir) -> tuple[list[str], list[Camera], np.ndarray]:
    """Image names (sorted), their pinhole Cameras and the (P, 3) float64 world points of a COLMAP model.

    sparse_dir: the folder with cameras.bin/images.bin/points3D.bin (``SCENE/sparse/0``; ``SCENE/sparse``
    and ``SCENE`` also work). Cameras: OpenCV axes, world units, PINHOLE/SIMPLE_PINHOLE intrinsics in
    pixels. Raises InputError for a missing or truncated model, or a camera with lens distortion.
    """
    m = load_sparse_model(sparse_dir)
    return m.names, m.cameras, m.points


# ---------------------------------------------------------------- pure pose math

def llff_poses_bounds(model: SparseModel) -> np.ndarray:
    """(N, 17) float64 LLFF rows for ``model`` (its name order), as LLFF's imgs2poses.py defines them.

    Each row is ``camera.to_llff_row``: the 3x5 [down, right, back | t | (H, W, focal)] camera-to-world,
    then near/far = the 0.1 and 99.9 percentiles of the camera z-depths (world units along the camera's
    forward axis) of the 3D points that image observes. An image that observes no point falls back to
    all points in front of it (LLFF itself would crash there).
    """
    rows = []
    for cam, ids in zip(model.cameras, model.point_ids_per_image):
        pts = model.points[ids] if len(ids) else model.points
        z = (pts - cam.center) @ cam.world_from_cam[:3, 2]
        if not len(ids):
            z = z[z > 0]
        if not len(z):
            raise InputError("the model has an image that sees no 3D point; re-run with more overlapping photos")
        rows.append(to_llff_row(cam, float(np.percentile(z, 0.1)), float(np.percentile(z, 99.9))))
    return np.stack(rows)


def rotation_angle_deg(r_a: np.ndarray, r_b: np.ndarray) -> float:
    """Angle in degrees of the relative rotation between two (3, 3) rotations."""
    r = np.asarray(r_a).T @ np.asarray(r_b)
    # atan2(sin, cos) stays accurate near 0 and 180 degrees, where arccos of the trace does not
    sin = np.linalg.norm([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2.0
    return float(np.degrees(np.arctan2(sin, (np.trace(r) - 1.0) / 2.0)))


def consecutive_rotation_jumps(cameras: list[Camera]) -> np.ndarray:
    """(N-1,) float64 degrees between each camera's orientation and the next one's (list order)."""
    return np.array([rotation_angle_deg(a.world_from_cam[:3, :3], b.world_from_cam[:3, :3])
                     for a, b in zip(cameras[:-1], cameras[1:])])
