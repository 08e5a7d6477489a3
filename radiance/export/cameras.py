"""Camera files other tools load: a transforms.json (instant-ngp, nerfstudio) and a COLMAP text model.

transforms.json: camera-to-world ``transform_matrix`` in OpenGL axes (radiance.camera.to_transforms), one
OPENCV camera with zero distortion, ``file_path`` of each image relative to the file's folder. Both tools
expect the scene near the origin at unit size (instant-ngp maps [-1.5, 1.5]^3 into its unit cube by
default), so the world is moved by a similarity: p_file = s * R (p - c), with c the centre of the run's
box, R the rotation turning the scene's up to +z, and s = 1 / (half the box's longest side), which puts
the object in [-1, 1]^3. The file records it as nerfstudio names it: ``applied_transform`` = [R | -R c]
(3 x 4) and ``applied_scale`` = s (p_file = applied_scale * applied_transform @ [p, 1]); undo it with
``original_pose``. ``aabb_scale`` is 1 for a run with a known background (the object is all there is) and
16 otherwise (a real background reaches beyond the box).

COLMAP: cameras.txt (PINHOLE, one camera per distinct intrinsics), images.txt (world-to-camera quaternion
qw qx qy qz and translation, image names relative to the image folder, no 2D points) and points3D.txt (the
dataset's sparse points when it has them, with no tracks), in the run's own world frame, unscaled.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from radiance.camera import Camera, to_colmap, to_transforms
from radiance.export.outputs import MARKER

AABB_SCALE_OBJECT = 1
AABB_SCALE_OPEN = 16
COLMAP_FILES = ("cameras.txt", "images.txt", "points3D.txt")  # cameras.txt first: it carries the marker


def basis_around(up) -> np.ndarray:
    """(3, 3) rotation whose columns (a, b, up) are a right-handed frame with ``up`` (unit) as its z axis."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    a = np.cross(up, [1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.cross(up, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    return np.stack([a, np.cross(up, a), up], axis=1)


def normalizing_similarity(box_min, box_max, up) -> tuple[np.ndarray, float]:
    """(applied_transform (3, 4) = [R | -R c], applied_scale s) that map the box into [-1, 1]^3 with ``up``
    along +z (see the module docstring)."""
    lo, hi = np.asarray(box_min, float), np.asarray(box_max, float)
    rotation = basis_around(up).T  # rows a, b, up: takes up to +z
    center = 0.5 * (lo + hi)
    return np.concatenate([rotation, (-rotation @ center)[:, None]], axis=1), 2.0 / float((hi - lo).max())


def moved_pose(world_from_cam: np.ndarray, applied: np.ndarray, scale: float) -> np.ndarray:
    """(4, 4) camera-to-world in the moved world p' = scale * applied @ [p, 1] (still rigid)."""
    out = np.eye(4)
    out[:3, :3] = applied[:, :3] @ world_from_cam[:3, :3]
    out[:3, 3] = scale * (applied[:, :3] @ world_from_cam[:3, 3] + applied[:, 3])
    return out


def original_pose(moved: np.ndarray, applied: np.ndarray, scale: float) -> np.ndarray:
    """(4, 4) camera-to-world in the original world of a pose that ``moved_pose`` moved (its inverse)."""
    rotation_t = applied[:, :3].T
    out = np.eye(4)
    out[:3, :3] = rotation_t @ moved[:3, :3]
    out[:3, 3] = rotation_t @ (moved[:3, 3] / scale - applied[:, 3])
    return out


def transforms_content(cams: list[Camera], file_paths: list[str], box_min, box_max, up,
                       known_background: bool) -> dict:
    """transforms.json content (see the module docstring): MARKER under ``generator`` first."""
    applied, scale = normalizing_similarity(box_min, box_max, up)
    moved = [replace(c, world_from_cam=moved_pose(c.world_from_cam, applied, scale)) for c in cams]
    meta = to_transforms(moved, file_paths)
    frames = meta.pop("frames")
    return {"generator": MARKER, "camera_model": "OPENCV", **meta, "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0,
            "aabb_scale": AABB_SCALE_OBJECT if known_background else AABB_SCALE_OPEN,
            "applied_transform": applied.tolist(), "applied_scale": scale, "frames": frames}


def rotation_to_quaternion(r: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion (w, x, y, z), w >= 0, of a (3, 3) rotation (COLMAP's qvec order)."""
    m = np.asarray(r, float)
    # the largest of 4w^2, 4x^2, 4y^2, 4z^2 gives the best-conditioned square root (Shepperd's method)
    diag = np.array([np.trace(m), m[0, 0] - m[1, 1] - m[2, 2], m[1, 1] - m[0, 0] - m[2, 2],
                     m[2, 2] - m[0, 0] - m[1, 1]])
    k = int(np.argmax(diag))
    root = 0.5 * np.sqrt(1.0 + diag[k])
    q = np.empty(4)
    q[k] = root
    cross = {0: (m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]),
             1: (m[2, 1] - m[1, 2], m[0, 1] + m[1, 0], m[0, 2] + m[2, 0]),
             2: (m[0, 2] - m[2, 0], m[0, 1] + m[1, 0], m[1, 2] + m[2, 1]),
             3: (m[1, 0] - m[0, 1], m[0, 2] + m[2, 0], m[1, 2] + m[2, 1])}[k]
    others = [i for i in range(4) if i != k]
    q[others] = np.asarray(cross) / (4.0 * root)
    return q if q[0] >= 0 else -q


def colmap_text(cams: list[Camera], names: list[str], points: np.ndarray | None) -> dict[str, str]:
    """COLMAP_FILES name -> text of a model of ``cams`` (image ``names``) and (P, 3) world ``points``."""
    intrinsics = [(c.width, c.height, c.fx, c.fy, c.cx, c.cy) for c in cams]
    camera_ids = {k: i + 1 for i, k in enumerate(dict.fromkeys(intrinsics))}
    cam_lines = [f"{i} PINHOLE {w} {h} {fx!r} {fy!r} {cx!r} {cy!r}" for (w, h, fx, fy, cx, cy), i in camera_ids.items()]
    image_lines = []
    for i, (cam, name, k) in enumerate(zip(cams, names, intrinsics), start=1):
        r, t = to_colmap(cam)
        values = " ".join(repr(float(x)) for x in (*rotation_to_quaternion(r), *t))
        image_lines += [f"{i} {values} {camera_ids[k]} {name}", ""]
    pts = np.zeros((0, 3)) if points is None else np.asarray(points, float)
    point_lines = [f"{i} {x!r} {y!r} {z!r} 128 128 128 0.0" for i, (x, y, z) in enumerate(pts.tolist(), start=1)]
    head = f"# {MARKER}\n"
    return {
        "cameras.txt": head + "# CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
                       f"# Number of cameras: {len(camera_ids)}\n" + "\n".join(cam_lines) + "\n",
        "images.txt": head + "# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n# POINTS2D[] as (X, Y, "
                      f"POINT3D_ID)\n# Number of images: {len(cams)}\n" + "\n".join(image_lines) + "\n",
        "points3D.txt": head + "# POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
                        f"# Number of points: {len(pts)}\n" + "".join(line + "\n" for line in point_lines),
    }
