"""Choosing how photos are matched: a walk or video is matched with its neighbours only, an unordered set
exhaustively; and spotting a folded model afterwards. Pure Python (no pycolmap), so the user's process and
the COLMAP child both use it.

Why. A capture walked around a symmetric object (a round can on repetitive floor tiles) has photos from
opposite sides that look alike; any matcher that pairs far-apart photos (exhaustive, or COLMAP's
sequential default with ``quadratic_overlap``, which pairs i with i+2^k) lets those false pairs fold the
model (beer: a 169-175 degree jump between consecutive frames). Frames of a walk or video only need their
neighbours, so ``auto`` first matches each photo with its next ``overlap`` (10) photos by name, no
quadratic jumps; if at least 80% of consecutive photos then match each other, and for at least half the
photos the best match is the next or previous photo (``sequence_evidence``: photos that all overlap, views
inside a room, pass the first test in any order), the set is a sequence and that is all, else (an
unordered photo set) guided exhaustive matching is added (``PosesOptions.guided``). Loop detection would
need a vocabulary-tree file that is not available offline; where the walk has a gap, ``bridge`` finds the
loops instead. A finished model whose consecutive photos turn more than 60 degrees (or, across a gap,
other than the matches across it say), in a set that behaves like a sequence, gets a warning (``folds``).
"""

from __future__ import annotations

import numpy as np

MATCHERS = ("auto", "exhaustive", "sequential")
SEQUENCE_FRACTION = 0.8  # this share of consecutive photos matching each other ...
NEIGHBOUR_FRACTION = 0.5  # ... and this share best matching the next or previous one: a sequence
MIN_INLIERS = 15  # verified inliers for two photos to count as matching each other
FOLD_DEG = 60.0  # consecutive frames of a walk or a video never turn this much
# A gap may turn more, by as much as the pairs matched across it say: a turn this far from it is a fold
# (beer without 0030-0036, at 360x640: the pairs say 74.5 deg, the bridged model 76.2, a fold 101).
GAP_TOL_DEG = 15.0


def sequence_evidence(n: int, inliers: dict[tuple[int, int], int], min_inliers: int,
                      window: int) -> tuple[float, float]:
    """How much photos 0..n-1 (name order) behave like frames of a walk: (share of consecutive pairs with
    at least ``min_inliers`` verified inliers, share of photos whose best-matching photo within ``window``
    places is an immediate neighbour). ``inliers``: (i, j), i < j -> verified inliers; missing pairs count 0.

    The first alone mistakes an unordered set whose photos all overlap (views inside a room) for a walk;
    the second tells them apart: in a walk the next frame is the closest view (beer: 99% of photos), in
    an unordered set one of the ~2 x window candidates by chance (a rendered set: 10%).
    """
    if n < 2:
        return 0.0, 0.0
    consecutive = sum(inliers.get((i, i + 1), 0) >= min_inliers for i in range(n - 1)) / (n - 1)
    best_is_neighbour = 0
    for i in range(n):
        near = [j for j in range(max(0, i - window), min(n, i + window + 1)) if j != i]
        best = max(near, key=lambda j: inliers.get((min(i, j), max(i, j)), 0))
        best_is_neighbour += abs(best - i) == 1
    return consecutive, best_is_neighbour / n


def is_sequence(consecutive: float, neighbour: float) -> bool:
    """Whether photos with this ``sequence_evidence`` are frames of a walk or a video."""
    return consecutive >= SEQUENCE_FRACTION and neighbour >= NEIGHBOUR_FRACTION


def folds(names: tuple[str, ...], jumps_deg: np.ndarray,
          gaps: dict[tuple[str, str], float | None] | None = None) -> list[tuple[str, str, float]]:
    """(photo, next photo, degrees) for every turn between consecutive ``names`` above FOLD_DEG, or, across
    a gap (``gaps``: (photo, next photo) -> the turn the pairs matched across it support, None when none
    agree), more than GAP_TOL_DEG from what those pairs support; jumps_deg: (N-1,) degrees, photo i to i+1."""
    gaps = gaps or {}
    out = []
    for i, d in enumerate(jumps_deg):
        pair = (names[i], names[i + 1])
        supported = gaps.get(pair)
        if (d > FOLD_DEG and supported is None) or (supported is not None and abs(d - supported) > GAP_TOL_DEG):
            out.append((*pair, float(d)))
    return out
