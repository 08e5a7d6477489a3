"""Bridging a walk's gaps (radiance.poses.bridge): where the chain of neighbouring matches breaks, which
pairs to match, and which matched pairs to believe, on cameras turning about one axis with rotations
worked out by hand. Pure numpy: milliseconds."""

import math

import numpy as np
import pytest

from radiance.poses import bridge, matching

STEP_DEG = 18.0  # the walk turns this much from one photo to the next


def rz(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])


def rx(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)], [0.0, math.sin(a), math.cos(a)]])


def test_chain_breaks_and_segments():
    n = 12
    walk = {(i, j): 100 // (j - i) for i in range(n) for j in range(i + 1, min(n, i + 4))}
    assert bridge.chain_breaks(n, walk, 15) == []
    gap = {(i, j): k for (i, j), k in walk.items() if not i <= 5 < j}  # nothing reaches across 5 | 6
    gap[(2, 9)] = 80  # a far pair reaching across is no link of the chain: it is what bridging judges
    assert bridge.chain_breaks(n, gap, 15) == [5]
    blurred = {(i, j): k for (i, j), k in walk.items() if 7 not in (i, j)}  # photo 7 matches nothing
    assert bridge.chain_breaks(n, blurred, 15) == []  # 6 and 8 still match across it
    model_of = [0] * 6 + [1] * 6
    segs = bridge.segments(n, [5], model_of)
    assert segs == [bridge.Segment(0, 6, 0), bridge.Segment(6, 12, 1)]
    # a model that spans the break is still cut there; unplaced photos between two models are a segment
    model_of = [0] * 4 + [None] * 2 + [0] * 3 + [1] * 3
    assert bridge.segments(n, [], model_of) == [bridge.Segment(0, 9, 0), bridge.Segment(9, 12, 1)]
    model_of = [0] * 4 + [None] * 2 + [1] * 6
    segs = bridge.segments(n, [], model_of)
    assert segs == [bridge.Segment(0, 4, 0), bridge.Segment(4, 6, None), bridge.Segment(6, 12, 1)]
    assert bridge.seam_photos(segs) == [0, 3, 4, 5, 6, 11]
    pairs = bridge.bridge_pairs(n, segs, {(1, 2), (2, 7)}, near=2)
    assert (0, 11) in pairs and (2, 7) in pairs  # a seam photo with every photo; a verified pair reaching across
    assert (1, 2) not in pairs  # inside a segment, neither photo at its end
    assert (2, 4) in pairs and (4, 8) not in pairs  # unplaced photo 4 reaches 2 places: 2..6


def walk_in_two_models(n=20, gap_after=9, gap_deg=STEP_DEG):
    """A walk turning STEP_DEG about z per photo (``gap_deg`` across the gap after ``gap_after``): the
    first part in model 0 (the true frame), the rest in model 1, whose frame is the true one turned by G.
    Returns the segments, cam_from_world per photo (in its model's frame), the true ones and G."""
    true = {i: rz(STEP_DEG * i + (gap_deg - STEP_DEG) * (i > gap_after)) for i in range(n)}
    g = rx(35.0) @ rz(-70.0)  # frame_1_from_true
    rotations = {i: (true[i] if i <= gap_after else true[i] @ g.T) for i in range(n)}
    segs = [bridge.Segment(0, gap_after + 1, 0), bridge.Segment(gap_after + 1, n, 1)]
    return segs, rotations, true, g


def test_symmetric_false_pairs_are_outvoted_by_the_walk():
    segs, rotations, true, _ = walk_in_two_models()
    flip = rz(180.0)  # the object seen from the opposite side looks the same: a false match's rotation
    noise = rx(4.0)
    pairs = {}
    for i, j in [(0, 19), (1, 19), (0, 18), (1, 18)]:  # the walk passing its start again: true pairs
        pairs[(i, j)] = (60, noise @ true[j] @ true[i].T)
    for i, j in [(0, 10), (1, 11), (2, 10), (3, 12), (0, 11), (4, 13)]:  # opposite sides: more, and stronger
        pairs[(i, j)] = (120, true[j] @ flip @ true[i].T)
    pairs[(0, 9)] = (90, true[9] @ flip @ true[0].T)  # false, inside the first model
    pairs[(0, 2)] = (200, true[2] @ true[0].T)  # true, inside the first model
    pairs[(5, 6)] = (40, None)  # matched, but no two-view rotation to judge it by
    keep, seams = bridge.judge_pairs(segs, rotations, pairs, near=2)
    assert keep == {(0, 19), (1, 19), (0, 18), (1, 18), (0, 2)}
    (seam,) = seams
    assert (seam.a, seam.b, seam.pairs) == (9, 10, 4)
    assert seam.turn_deg == pytest.approx(STEP_DEG, abs=4.5)  # the walk's own step, not 180 - 18


def test_a_few_chance_pairs_do_not_outvote_the_walk():
    # a 75-degree gap; three weak pairs agree by chance on a rotation that would turn less across it
    segs, rotations, true, g = walk_in_two_models(gap_deg=75.0)
    chance = rx(55.0) @ rz(-60.0)  # frame_true_from_frame_true', what the chance pairs imply
    turn = bridge.angle_deg(true[10] @ chance @ true[9].T)
    assert bridge.angle_deg(chance) > bridge.AGREE_DEG and turn < 75.0  # a separate, smaller turn
    pairs = {(i, j): (60, true[j] @ true[i].T) for i, j in [(0, 19), (1, 19), (0, 18), (1, 18)]}
    pairs.update({(i, j): (20, true[j] @ chance @ true[i].T) for i, j in [(2, 12), (3, 13), (4, 14)]})
    keep, (seam,) = bridge.judge_pairs(segs, rotations, pairs, near=2)
    assert seam.turn_deg == pytest.approx(75.0, abs=1e-6) and seam.pairs == 4
    assert keep == {(0, 19), (1, 19), (0, 18), (1, 18)}


def test_a_seam_too_few_pairs_reach_across_is_left_undecided():
    segs, rotations, true, _ = walk_in_two_models()
    pairs = {(0, 19): (60, true[19] @ true[0].T), (1, 19): (60, true[19] @ true[1].T)}  # two: too few
    keep, seams = bridge.judge_pairs(segs, rotations, pairs, near=2)
    assert keep == set() and seams[0].turn_deg is None and seams[0].pairs == 0


def test_unplaced_photos_keep_only_near_pairs():
    segs = [bridge.Segment(0, 5, 0), bridge.Segment(5, 7, None), bridge.Segment(7, 12, 0)]
    rotations = {i: rz(STEP_DEG * i) for i in range(12) if not 5 <= i < 7}
    pairs = {(4, 5): (50, None), (5, 11): (50, None), (6, 7): (50, None)}
    keep, _ = bridge.judge_pairs(segs, rotations, pairs, near=3)
    assert keep == {(4, 5), (6, 7)}


def test_mean_rotation_and_folds_across_gaps():
    rots = np.stack([rz(10.0), rz(20.0)])
    assert bridge.angle_deg(bridge.mean_rotation(rots, np.array([1.0, 1.0])).T @ rz(15.0)) == pytest.approx(0, abs=1e-6)
    names = ("a", "b", "c", "d")
    jumps = np.array([10.0, 75.0, 10.0])
    assert matching.folds(names, jumps) == [("b", "c", 75.0)]  # a walk never turns 75 degrees ...
    assert matching.folds(names, jumps, {("b", "c"): 72.0}) == []  # ... but a gap may, if its matches say so
    assert matching.folds(names, jumps, {("b", "c"): 40.0}) == [("b", "c", 75.0)]
    assert matching.folds(names, np.array([10.0, 50.0, 10.0]), {("b", "c"): 20.0}) == [("b", "c", 50.0)]
    assert matching.folds(names, np.array([10.0, 101.0, 10.0]), {("b", "c"): None}) == [("b", "c", 101.0)]
