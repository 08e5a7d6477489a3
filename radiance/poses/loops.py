"""Closing the loops of a walk: which photo pairs to match once the walk is mapped, and which of those
matches to believe. Pure numpy (no pycolmap): ``colmap_stages.loops`` feeds it the poses and the matches.

Why. The sequential pass matches each photo with its neighbours in the walk only, so a walk that passes
the same view again (beer walks round the can 1.6 times) is mapped as an open chain whose error grows
along it: beer's walk and the same walk without 0030-0036 came out 0.55-1.2 degrees apart, photo for
photo, most of it a steady turn growing towards the end. Matching each photo with the photos of the
other passes that look the same way from nearby (by the mapping's poses) ties the passes together when
the photos are mapped again. A loop pair is kept only when its two-view rotation agrees with the poses
to within LOOP_AGREE_DEG: what a chain drifts is a few degrees, the can's symmetric false matches (the
same label from the opposite side) are about 180 off.
"""

from __future__ import annotations

import numpy as np

from radiance.poses.bridge import angle_deg

LOOP_VIEW_DEG = 20.0  # a candidate looks within this of the photo's own viewing direction
LOOP_REACH = 0.5  # and stands within this fraction of the cameras' spread (mean distance from their centroid)
LOOP_PER_PHOTO = 3  # the candidates nearest in viewing direction, per photo
LOOP_AGREE_DEG = 10.0  # a loop pair's two-view rotation within this of the one its two poses give


def loop_pairs(rotations: dict[int, np.ndarray], centres: dict[int, np.ndarray], near: int) -> list[tuple[int, int]]:
    """(i, j), i < j, more than ``near`` places apart: for each photo the LOOP_PER_PHOTO photos looking the
    most nearly the same way (within LOOP_VIEW_DEG) from within LOOP_REACH of the spread. rotations:
    photo -> (3, 3) cam_from_world; centres: photo -> (3,) camera centre, in one model's frame."""
    photos = sorted(rotations)
    if len(photos) < 2:
        return []
    view = np.stack([rotations[i][2] for i in photos])  # the cameras' +z (viewing) axes in the world
    where = np.stack([centres[i] for i in photos])
    spread = float(np.linalg.norm(where - where.mean(0), axis=1).mean())
    cos = np.clip(view @ view.T, -1.0, 1.0)
    dist = np.linalg.norm(where[:, None] - where[None], axis=2)
    index = np.asarray(photos)
    far = np.abs(index[:, None] - index[None]) > near
    ok = far & (cos >= np.cos(np.radians(LOOP_VIEW_DEG))) & (dist <= LOOP_REACH * spread)
    pairs = set()
    for a in range(len(photos)):
        candidates = np.flatnonzero(ok[a])
        for b in candidates[np.argsort(-cos[a, candidates])][:LOOP_PER_PHOTO]:
            i, j = sorted((photos[a], photos[int(b)]))
            pairs.add((i, j))
    return sorted(pairs)


def agreeing_pairs(rotations: dict[int, np.ndarray], found: dict[tuple[int, int], tuple[int, np.ndarray | None]],
                   min_inliers: int) -> set[tuple[int, int]]:
    """The loop pairs of ``found`` ((i, j) -> (inliers, cam_j_from_cam_i or None)) with at least
    ``min_inliers`` inliers whose two-view rotation is within LOOP_AGREE_DEG of rotations[j] rotations[i]^T."""
    keep = set()
    for (i, j), (k, r_ij) in found.items():
        if r_ij is not None and k >= min_inliers and angle_deg(r_ij.T @ rotations[j] @ rotations[i].T) < LOOP_AGREE_DEG:
            keep.add((i, j))
    return keep
