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

Across a bridged gap nothing matches by descriptors alone (beer without 0031-0034: 0030 and 0035 share no
match that passes the ratio test; the bridge joined the pieces through the second pass, so the far side
hung from the walk on one side only, 1-2 degrees off). There the photos within SEAM_REACH places of the
seam are matched under the epipolar geometry their poses give (``epipolar_matches``): a feature's
candidates are only those within SEAM_EPIPOLAR_PX of its epipolar line, which leaves the ratio test
something to tell apart (30-54 verified matches a pair there).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from radiance.poses.bridge import angle_deg

LOOP_VIEW_DEG = 20.0  # a candidate looks within this of the photo's own viewing direction
LOOP_REACH = 0.5  # and stands within this fraction of the cameras' spread (mean distance from their centroid)
LOOP_PER_PHOTO = 3  # the candidates nearest in viewing direction, per photo
LOOP_AGREE_DEG = 10.0  # a loop pair's two-view rotation within this of the one its two poses give
SEAM_REACH = 3  # across a seam: the 3 photos on each side nearest it, each with each
SEAM_EPIPOLAR_PX = 8.0  # a candidate match lies within this of the epipolar line the poses give
RATIO = 0.8  # the best candidate's descriptor distance under this times the second best's (Lowe's test)
MAX_DESCRIPTOR_DIST = 0.7  # and at most this (unit-length descriptors; COLMAP's SIFT matcher's default)


class LoopCounts(NamedTuple):
    """What closing a walk's loops did: loop pairs matched and kept (their rotation agrees with the poses),
    pairs across its gaps matched under the poses' epipolar geometry and kept, and whether the mapping with
    them was kept (it placed as many photos as the one before)."""

    matched: int
    kept: int
    seam_matched: int
    seam_kept: int
    closed: bool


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


def seam_pairs(seams: list[tuple[int, int]], placed: set[int]) -> list[tuple[int, int]]:
    """(i, j) across each seam (a, b) (the last placed photo before a gap, the first after): the SEAM_REACH
    placed photos up to a with the SEAM_REACH from b on, each with each."""
    pairs = set()
    for a, b in seams:
        before = sorted(i for i in placed if i <= a)[-SEAM_REACH:]
        after = sorted(j for j in placed if j >= b)[:SEAM_REACH]
        pairs |= {(i, j) for i in before for j in after}
    return sorted(pairs)


def essential(r_i: np.ndarray, t_i: np.ndarray, r_j: np.ndarray, t_j: np.ndarray) -> np.ndarray:
    """(3, 3) essential matrix of photo j relative to photo i (x_j^T E x_i = 0 for normalized image points)
    from their cam_from_world rotations r and translations t."""
    r = r_j @ r_i.T
    t = t_j - r @ t_i
    cross = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    return cross @ r


def epipolar_matches(x_i: np.ndarray, desc_i: np.ndarray, x_j: np.ndarray, desc_j: np.ndarray, e: np.ndarray,
                     max_dist: float) -> np.ndarray:
    """(m, 2) uint32 indices of features of photo i and j that match under the essential matrix ``e``: x_i,
    x_j (n, 2) normalized image points, desc (n, d) descriptors. A feature's candidates are those within
    ``max_dist`` (normalized units) of its epipolar line; its best candidate must pass the ratio test
    (RATIO, among the candidates) and choose it back."""
    if len(x_i) == 0 or len(x_j) == 0:
        return np.zeros((0, 2), np.uint32)
    h_i, h_j = np.c_[x_i, np.ones(len(x_i))], np.c_[x_j, np.ones(len(x_j))]
    lines = h_i @ e.T  # (n_i, 3): each feature's epipolar line in photo j
    near = np.abs(lines @ h_j.T) <= max_dist * np.linalg.norm(lines[:, :2], axis=1, keepdims=True)
    a = desc_i / np.maximum(np.linalg.norm(desc_i, axis=1, keepdims=True), 1e-12)
    b = desc_j / np.maximum(np.linalg.norm(desc_j, axis=1, keepdims=True), 1e-12)
    dist = np.sqrt(np.maximum(2.0 - 2.0 * (a @ b.T), 0.0))
    dist[~near] = np.inf
    order = np.argsort(dist, axis=1)[:, :2]
    rows = np.arange(len(x_i))
    best = dist[rows, order[:, 0]]
    second = dist[rows, order[:, 1]] if dist.shape[1] > 1 else np.full(len(rows), np.inf)
    back = np.argmin(dist, axis=0)  # each feature of j's best in i
    keep = (best <= MAX_DESCRIPTOR_DIST) & (best < RATIO * second) & (back[order[:, 0]] == rows)
    return np.stack([rows[keep], order[keep, 0]], axis=1).astype(np.uint32)


def agreeing_pairs(rotations: dict[int, np.ndarray], found: dict[tuple[int, int], tuple[int, np.ndarray | None]],
                   min_inliers: int) -> set[tuple[int, int]]:
    """The loop pairs of ``found`` ((i, j) -> (inliers, cam_j_from_cam_i or None)) with at least
    ``min_inliers`` inliers whose two-view rotation is within LOOP_AGREE_DEG of rotations[j] rotations[i]^T."""
    keep = set()
    for (i, j), (k, r_ij) in found.items():
        if r_ij is not None and k >= min_inliers and angle_deg(r_ij.T @ rotations[j] @ rotations[i].T) < LOOP_AGREE_DEG:
            keep.add((i, j))
    return keep
