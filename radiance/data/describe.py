"""``radiance info DATA``: a dataset folder summarised in a few lines, without keeping its pixels."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from radiance.data.dataset import scan, scene_frame
from radiance.data.pixels import decode
from radiance.frame import describe as frame_text


def describe(path) -> str:
    """Multi-line summary of a dataset folder: format, images, split, cameras, bbox and near/far bounds.

    Decodes every image once (to catch unreadable ones) without keeping it. Raises InputError.
    """
    root = Path(path)
    plan = scan(root, 1)
    with_alpha = sum(decode(p).alpha is not None for p in plan.paths)
    cam0 = plan.cameras[0]
    centres = np.array([c.center for c in plan.cameras])
    frame, bbox = scene_frame(root, plan)
    box_from = "manifest.json" if plan.bbox is not None else "the frame"
    rows = [("dataset", str(root)), ("format", f"{plan.format} ({plan.source})"),
            ("images", f"{len(plan.paths)} x {cam0.width}x{cam0.height} px"),
            ("split", f"{len(plan.train)} train, {len(plan.test)} test ({plan.split_rule})"),
            ("camera", _intrinsics_summary(plan.cameras)),
            ("centres", f"{_vec(centres.min(0))} .. {_vec(centres.max(0))} (world units)"),
            ("frame", frame_text(frame)),
            ("bbox", "unknown" if bbox is None else f"{_vec(bbox[0])} .. {_vec(bbox[1])} (from {box_from})")]
    if plan.distortion is not None:
        lenses = [d for d in plan.distortion if d is not None]
        rows.append(("lens", f"{len(lenses)} photos with OpenCV lens distortion ({lenses[0].describe()}"
                             f"{', first photo' if len(set(lenses)) > 1 else ''}), undistorted when loaded"))
    if plan.bounds is None:
        rows.append(("near/far", "unknown"))
    else:
        near, far = plan.bounds[:, 0], plan.bounds[:, 1]
        rows.append(("near/far", f"near {near.min():.3g}..{near.max():.3g}, far {far.min():.3g}..{far.max():.3g}"
                                 " (world units)"))
    if with_alpha:
        rows.append(("alpha", f"{with_alpha} RGBA images, composited over the background (white by default)"))
    elif plan.background is not None:
        rows.append(("backdrop", f"{_vec(plan.background)} sRGB"))
    return "\n".join(f"{key:9s} {value}" for key, value in rows)


def _vec(v) -> str:
    return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"


def _intrinsics_summary(cams) -> str:
    """One line: pinhole intrinsics (a value, or the min..max range over images) and the first camera's fov."""
    parts, all_shared = [], True
    for key in ("fx", "fy", "cx", "cy"):
        v = np.array([getattr(c, key) for c in cams])
        shared = np.ptp(v) <= 1e-9 * abs(v).max()
        all_shared &= shared
        parts.append(f"{key} {v.min():.2f}" if shared else f"{key} {v.min():.2f}..{v.max():.2f}")
    c = cams[0]
    fov_x, fov_y = (math.degrees(a) for a in c.fov)
    which = "" if all_shared else " (first image)"
    return f"pinhole, {', '.join(parts)} px; fov {fov_x:.1f} x {fov_y:.1f} deg{which}"
