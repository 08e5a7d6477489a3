"""COLMAP folders: a pinhole sparse model (sparse/0/ or sparse/) + images/; every 8th image held out.

The model is read by radiance.poses.model (its own .bin reader, never pycolmap), which refuses cameras with
lens distortion: `radiance poses` writes undistorted PINHOLE models, which load here as they are. Near/far
come from the points each image sees, as LLFF's imgs2poses makes them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from radiance.camera import project
from radiance.data.pixels import common_size
from radiance.data.plan import HOLDOUT_EVERY, Plan, fit_camera, holdout
from radiance.data.readers import inside
from radiance.errors import InputError


def sparse_dir(root: Path) -> Path | None:
    """The COLMAP model folder of ``root`` (sparse/0, or sparse as undistortion writes it), or None."""
    for d in (root / "sparse" / "0", root / "sparse"):
        if (d / "cameras.bin").is_file():
            return d
    return None


def scan_colmap(root: Path, downscale: int) -> Plan:
    """Plan of a COLMAP folder: a pinhole sparse model + images/; near/far from its points, as LLFF does."""
    from radiance.poses import model as colmap_model  # lazily: radiance.poses imports its whole package

    sparse = sparse_dir(root)
    model = colmap_model.load_sparse_model(sparse)
    if not model.names:
        raise InputError(f"{sparse}: the COLMAP model has no registered images; re-run `radiance poses`")
    folder = root / "images"
    if not folder.is_dir():
        raise InputError(f"{folder} is missing; the COLMAP model in {sparse} needs its photos there")
    paths = tuple(folder / n for n in model.names)
    for name, p in zip(model.names, paths):
        if not inside(root, p):
            raise InputError(f"{sparse / 'images.bin'}: image {name} leads outside {root}; keep the photos "
                             f"in {folder}")
        if not p.is_file():
            raise InputError(f"{p} is missing; the COLMAP model in {sparse} lists it")
    size = common_size(paths)
    cams = tuple(fit_camera(c, size, p, f"{sparse / 'cameras.bin'}: image {n}")
                 for c, p, n in zip(model.cameras, paths, model.names))
    train, test = holdout(len(paths), HOLDOUT_EVERY)
    bounds = point_bounds(model.cameras, model.points, model.point_ids_per_image)
    return Plan("colmap", f"{sparse.relative_to(root).as_posix()}/ + images/", paths, tuple(model.names), cams,
                train, test, "every 8th held out", downscale, None, bounds, points=model.points)


def point_bounds(cameras, points: np.ndarray, ids_per_image) -> np.ndarray | None:
    """(N, 2) near/far per camera as LLFF's imgs2poses makes them (and radiance.poses.model.llff_poses_bounds):
    the 0.1 and 99.9 percentiles of the camera depths (world units) of the (P, 3) world points each image
    observes; all points in front of it when it observes none; None when the model has no such points."""
    out = np.empty((len(cameras), 2))
    for i, (cam, ids) in enumerate(zip(cameras, ids_per_image)):
        z = project(cam, points[ids] if len(ids) else points)[2]
        z = z if len(ids) else z[z > 0]
        if len(z) == 0:
            return None
        out[i] = np.percentile(z, [0.1, 99.9])
    return out
