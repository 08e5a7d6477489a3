"""LLFF folders: poses_bounds.npy rows matching images/ (or images_N/ for downscale N) sorted by name.

Each row holds a camera (radiance.camera states the layout) and its near/far bounds; every 8th image is
held out. Rows must be finite, declare an image size in 1..MAX_SIDE px and bounds 0 < near < far.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from radiance.camera import from_llff_rows
from radiance.data.pixels import common_size
from radiance.data.plan import HOLDOUT_EVERY, MAX_SIDE, Plan, fit_camera, holdout
from radiance.data.readers import list_images, load_npy, one_line
from radiance.errors import InputError


def scan_llff(root: Path, downscale: int) -> Plan:
    """Plan of an LLFF folder: poses_bounds.npy rows match images/ (or images_N/) sorted by name."""
    pb = root / "poses_bounds.npy"
    folder, factor = root / "images", downscale
    if downscale > 1 and (root / f"images_{downscale}").is_dir():
        folder, factor = root / f"images_{downscale}", 1
    paths = list_images(folder)
    rows = load_npy(pb)
    try:
        cams, bounds = from_llff_rows(rows)
    except ValueError as exc:
        raise InputError(f"{pb}: {one_line(exc)}; re-create it (radiance poses)") from None
    check_sizes(pb, rows)
    check_bounds(pb, bounds)
    if len(cams) != len(paths):
        raise InputError(f"{pb} has {len(cams)} pose rows but {folder} has {len(paths)} images; "
                         f"it needs one row per image, in name order")
    size = common_size(paths)
    cams = tuple(fit_camera(c, size, p, f"{pb}: row {i}") for i, (c, p) in enumerate(zip(cams, paths)))
    train, test = holdout(len(paths), HOLDOUT_EVERY)
    return Plan("llff", f"poses_bounds.npy + {folder.name}/", tuple(paths), tuple(p.name for p in paths), cams,
                train, test, "every 8th held out", factor, None, bounds)


def check_sizes(path: Path, rows: np.ndarray) -> None:
    """InputError naming the first (N, 17) LLFF row whose declared image size lies outside 1..MAX_SIDE px."""
    hw = np.asarray(rows, dtype=np.float64)[:, [4, 9]]  # the hwf column's height and width
    bad = np.flatnonzero(~np.all((hw >= 1) & (hw <= MAX_SIDE), axis=1))
    if len(bad):
        h, w = hw[bad[0]]
        raise InputError(f"{path}: row {bad[0]} declares a {w:g} x {h:g} px image size, outside 1..{MAX_SIDE}; "
                         f"re-create it (radiance poses)")


def check_bounds(path: Path, bounds: np.ndarray, fix: str = "re-create it (radiance poses)") -> None:
    """InputError naming the first row of (N, 2) near/far bounds that breaks 0 < near < far."""
    near, far = bounds[:, 0], bounds[:, 1]
    bad = np.flatnonzero(~((near > 0) & (far > near)))
    if len(bad):
        i = bad[0]
        raise InputError(f"{path}: row {i} has near {near[i]:g} and far {far[i]:g} (world units); bounds need "
                         f"0 < near < far; {fix}")
