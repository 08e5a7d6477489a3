"""Bridging the gaps of a walk: which photo pairs to match after the sequential pass, and which of those
matches to believe. Pure numpy (no pycolmap): ``colmap_stages.bridge`` feeds it the database and the
first mapping, and the user's process uses its fold rule.

Why. A hand-held walk can turn sharply once between two photos (a gap). The sequential pass then finds
no match across the gap, and the mapper splits the walk (beer without 0031-0034, a 43-degree gap: 36 of
67 placed), or pairs that reach across the gap by chance fold it (beer without 0030-0036: 0029 -> 0037
turns 101 degrees, the full walk says 60). Matching the photos at the ends of each piece against every
other photo finds where the walk passes the same view again (beer walks round the can 1.6 times), but
also many false matches: the can on its square floor tiles looks the same from the opposite side, and
those pairs match as strongly (beer: 0000 and 0070, 178 degrees apart, share 117 inliers).

So the matches are judged against the poses of the first mapping. Each piece of the walk (``Segment``:
photos between two seams, placed in one model) has its own frame, consistent inside; a pair's two-view
rotation (cam_j_from_cam_i) and the two photos' poses give the rotation between their pieces' frames
(``frame_rotation``). True pairs agree on it (within AGREE_DEG: measured errors 0.5-37 degrees, the
largest on planar pairs), symmetric false ones on another, 180 degrees off, and the rest scatter. The
symmetric false pairs may be the more (beer without 0030-0036, at 720x1280: 35 against 22), but they
put the far side of the gap on the far side of the object: of the rotations enough pairs support, the
best supported that turns at most MAX_GAP_DEG across the seam wins. Only pairs that agree with the
chosen rotations (and pairs inside a piece that agree with its own poses) are kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

AGREE_DEG = 45.0  # a pair agrees with a rotation within this (true: <= 37 deg off; symmetric false: >= 140)
# A gap turns at most this: symmetric false matches, often the best supported, put the far side of a gap
# of g degrees on the far side of the object, 180 - g degrees away (beer without 0030-0036: 103 deg for a
# 76-degree gap, the full walk's turn between 0029 and 0037).
MAX_GAP_DEG = 90.0
MIN_BRIDGE_PAIRS = 3  # pairs that must agree on a rotation across a seam before it is believed
HOP = 2  # a seam: no photo within HOP places on one side matches one within HOP places on the other


@dataclass(frozen=True)
class Segment:
    """Photos start..stop-1 (name order) between two seams; model: the index of the model that holds
    them (their poses share its frame), None when the first mapping placed none of them."""

    start: int
    stop: int
    model: int | None


@dataclass(frozen=True)
class Seam:
    """Between the last placed photo ``a`` of one placed segment and the first ``b`` of the next: the
    turn (degrees) the kept pairs support, None when too few pairs reach across; ``pairs``: how many."""

    a: int
    b: int
    turn_deg: float | None
    pairs: int


def angle_deg(r: np.ndarray) -> float:
    """Rotation angle (degrees) of a (3, 3) rotation matrix."""
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))


def chain_breaks(n: int, inliers: dict[tuple[int, int], int], min_inliers: int) -> list[int]:
    """Positions b (0 <= b < n-1) where the walk 0..n-1 breaks between photo b and b+1: no pair (i, j),
    i <= b < j, j - i <= HOP has ``min_inliers`` verified inliers. One photo that matches nothing (a
    blurred frame) is no break: its neighbours match each other across it."""
    crossed = np.zeros(max(n - 1, 0), dtype=bool)
    for (i, j), k in inliers.items():
        if 0 < j - i <= HOP and k >= min_inliers:
            crossed[i:j] = True
    return [int(b) for b in np.flatnonzero(~crossed)]


def segments(n: int, breaks: list[int], model_of: list[int | None]) -> list[Segment]:
    """The walk 0..n-1 cut at ``breaks`` and wherever the model holding the photos changes; model_of:
    (n,) model index per photo, None where unplaced. An unplaced photo inside a placed run (one blurred
    frame) does not cut it."""
    cuts = set(b + 1 for b in breaks)
    placed = [i for i in range(n) if model_of[i] is not None]
    for a, b in zip(placed[:-1], placed[1:]):
        if model_of[a] != model_of[b]:
            cuts.add(a + 1)
            if b > a + 1:
                cuts.add(b)  # the unplaced photos between two models are a segment of their own
    edges = [0, *sorted(c for c in cuts if 0 < c < n), n]
    out = []
    for start, stop in zip(edges[:-1], edges[1:]):  # the placed photos of a segment share one model
        models = [model_of[i] for i in range(start, stop) if model_of[i] is not None]
        out.append(Segment(start, stop, models[0] if models else None))
    return out


def seam_photos(segs: list[Segment]) -> list[int]:
    """Photos to match beyond their neighbours: both ends of each placed segment and every photo of an
    unplaced one."""
    out = set()
    for s in segs:
        out |= {s.start, s.stop - 1} if s.model is not None else set(range(s.start, s.stop))
    return sorted(out)


def bridge_pairs(n: int, segs: list[Segment], verified: set[tuple[int, int]], near: int) -> list[tuple[int, int]]:
    """(i, j), i < j, to match (again) for bridging: the ends of each placed segment with every other
    photo, each unplaced photo with the photos up to ``near`` places away (nothing could vouch for a
    farther match), and every ``verified`` pair that reaches from one segment into another (matched
    again, it gets the two-view rotation it is judged by)."""
    seg_of = _segment_index(n, segs)
    pairs = set()
    for s in seam_photos(segs):
        reach = range(n) if segs[seg_of[s]].model is not None else range(max(0, s - near), min(n, s + near + 1))
        pairs |= {(min(s, j), max(s, j)) for j in reach if j != s}
    pairs |= {p for p in verified if seg_of[p[0]] != seg_of[p[1]]}
    return sorted(pairs)


def frame_rotation(r_i: np.ndarray, r_j: np.ndarray, r_ij: np.ndarray) -> np.ndarray:
    """(3, 3) frame_j_from_frame_i implied by one pair: r_i, r_j: cam_from_world of photos i and j, each
    in its own segment's frame; r_ij: cam_j_from_cam_i from their two-view geometry."""
    return r_j.T @ r_ij @ r_i


def judge_pairs(segs: list[Segment], rotations: dict[int, np.ndarray],
                pairs: dict[tuple[int, int], tuple[int, np.ndarray | None]],
                near: int) -> tuple[set[tuple[int, int]], list[Seam]]:
    """Which bridge ``pairs`` to keep, and what each seam between placed segments turned out to be.

    rotations: photo -> (3, 3) cam_from_world in its segment's model frame (placed photos);
    pairs: (i, j) -> (inliers, cam_j_from_cam_i or None); near: a pair with an unplaced photo is kept
    only when the two are at most this many places apart (nothing can vouch for it otherwise).
    """
    seg_of = _segment_index(max((s.stop for s in segs), default=0), segs)
    posed = [k for k, s in enumerate(segs) if s.model is not None]
    # segment -> (group, frame_group_from_frame_segment): segments joined by decided seams share a group
    frames = {posed[0]: (0, np.eye(3))} if posed else {}
    seams = []
    for s, t in zip(posed[:-1], posed[1:]):
        seam, f_ts = _decide_seam(segs[s], segs[t], s, t, seg_of, rotations, pairs)
        seams.append(seam)
        group, f_gs = frames[s]
        frames[t] = (group, f_gs @ f_ts.T) if f_ts is not None else (group + 1, np.eye(3))
    keep = set()
    for (i, j), (k, r_ij) in pairs.items():
        if i not in rotations or j not in rotations:
            if abs(i - j) <= near:
                keep.add((i, j))
            continue
        (gi, fi), (gj, fj) = frames[seg_of[i]], frames[seg_of[j]]
        if r_ij is not None and gi == gj:
            expected = fj.T @ fi  # frame_j_from_frame_i
            if angle_deg(frame_rotation(rotations[i], rotations[j], r_ij).T @ expected) < AGREE_DEG:
                keep.add((i, j))
    return keep, seams


def _decide_seam(seg_s: Segment, seg_t: Segment, s: int, t: int, seg_of: list[int],
                 rotations: dict[int, np.ndarray], pairs: dict) -> tuple[Seam, np.ndarray | None]:
    """The seam between placed segments s < t and frame_t_from_frame_s (None: too few pairs agree)."""
    a = max(i for i in range(seg_s.start, seg_s.stop) if i in rotations)
    b = min(i for i in range(seg_t.start, seg_t.stop) if i in rotations)
    votes, weights = [], []  # frame_t_from_frame_s of each pair reaching across, its inliers
    for (i, j), (k, r_ij) in pairs.items():
        if r_ij is None or i not in rotations or j not in rotations or {seg_of[i], seg_of[j]} != {s, t}:
            continue
        f = frame_rotation(rotations[i], rotations[j], r_ij)
        votes.append(f if seg_of[i] == s else f.T)
        weights.append(k)
    if len(votes) < MIN_BRIDGE_PAIRS:
        return Seam(a, b, None, 0), None
    f, w = np.stack(votes), np.asarray(weights, dtype=float)
    # agree[p, q]: votes p and q within AGREE_DEG (trace(F_p^T F_q) = 1 + 2 cos(angle))
    agree = np.einsum("pij,qij->pq", f, f) > 1.0 + 2.0 * np.cos(np.radians(AGREE_DEG))
    left = np.ones(len(f), dtype=bool)
    while left.sum() >= MIN_BRIDGE_PAIRS:  # clusters, the best supported first: the first plausible one wins
        centre = int(np.argmax(np.where(left, (agree & left) @ w, -1.0)))
        members = agree[centre] & left
        left &= ~members
        if members.sum() < MIN_BRIDGE_PAIRS:
            continue
        mean = mean_rotation(f[members], w[members])
        turn = angle_deg(rotations[b] @ mean @ rotations[a].T)
        if turn <= MAX_GAP_DEG:
            return Seam(a, b, turn, int(members.sum())), mean
    return Seam(a, b, None, 0), None


def mean_rotation(rots: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(3, 3) rotation nearest (chordal L2) the ``weights``-weighted mean of (m, 3, 3) rotations ``rots``."""
    u, _, vt = np.linalg.svd(np.einsum("m,mij->ij", weights, rots))
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt


def _segment_index(n: int, segs: list[Segment]) -> list[int]:
    """(n,) index of the segment each photo is in."""
    out = [0] * n
    for k, s in enumerate(segs):
        out[s.start:s.stop] = [k] * (s.stop - s.start)
    return out
