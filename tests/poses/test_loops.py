"""Closing a walk's loops (radiance.poses.loops): which pairs of a mapped walk to match across its passes,
and which matches to believe, on a walk of 1.5 turns round an object with poses worked out by hand. Pure
numpy: milliseconds."""

import math

import numpy as np

from radiance.poses import loops

N, TURNS, RADIUS = 60, 1.5, 4.0  # 60 photos, 9 degrees apart, round a point at 4 units


def pose(azimuth_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(cam_from_world rotation, centre) of a camera on the circle at ``azimuth_deg``, looking at the origin
    (+z forward, y down as COLMAP's)."""
    a = math.radians(azimuth_deg)
    centre = RADIUS * np.array([math.cos(a), math.sin(a), 0.0])
    forward = -centre / RADIUS
    down = np.array([0.0, 0.0, -1.0])
    right = np.cross(down, forward)
    return np.stack([right, down, forward]), centre


def walk() -> tuple[dict, dict]:
    poses = [pose(360.0 * TURNS * i / N) for i in range(N)]
    return {i: r for i, (r, _) in enumerate(poses)}, {i: c for i, (_, c) in enumerate(poses)}


def test_loop_pairs_join_the_passes_that_look_the_same_way():
    rotations, centres = walk()
    pairs = loops.loop_pairs(rotations, centres, near=20)
    assert pairs and all(j - i > 20 for i, j in pairs)
    per_turn = N / TURNS  # 40 photos a turn: photo i and i + 40 see the same side
    assert all(abs((j - i) - per_turn) <= 2 for i, j in pairs)  # within 2 photos (18 deg) of the same view
    assert set(range(N - int(per_turn))) <= {i for i, _ in pairs}  # every photo the second pass comes back to
    assert max(sum(i in p for p in pairs) for i in range(N)) <= 2 * loops.LOOP_PER_PHOTO


def test_a_walk_that_never_comes_back_has_no_loop_pairs_and_one_turn_joins_its_ends():
    rotations, centres = walk()
    half = {i: r for i, r in rotations.items() if i < 20}
    assert loops.loop_pairs(half, centres, near=5) == []
    once = {i: r for i, r in rotations.items() if i < 40}  # one turn: photo 39 is 9 degrees short of photo 0
    assert all(i <= 2 and j >= 37 for i, j in loops.loop_pairs(once, centres, near=20))
    assert (0, 39) in loops.loop_pairs(once, centres, near=20)
    assert loops.loop_pairs({0: rotations[0]}, centres, near=0) == []


def test_only_pairs_whose_rotation_agrees_with_the_poses_are_kept():
    rotations, _ = walk()
    true = rotations[41] @ rotations[1].T  # cam_41_from_cam_1 as the poses give it
    drifted = true @ pose(6.0)[0] @ pose(0.0)[0].T  # the chain drifted 6 degrees: still the same view
    flipped = true @ pose(180.0)[0] @ pose(0.0)[0].T  # the can's label seen from the opposite side
    found = {(1, 41): (80, true), (2, 42): (80, drifted), (3, 43): (80, flipped), (4, 44): (5, true),
             (5, 45): (80, None)}
    assert loops.agreeing_pairs(rotations, found, min_inliers=15) == {(1, 41), (2, 42)}


def test_seam_pairs_join_the_photos_nearest_each_side_of_a_gap():
    placed = set(range(10)) - {6}  # photo 6 not placed
    assert loops.seam_pairs([(4, 7)], placed) == [(i, j) for i in (2, 3, 4) for j in (7, 8, 9)]
    assert loops.seam_pairs([(1, 2)], {0, 1, 2}) == [(0, 2), (1, 2)]
    assert loops.seam_pairs([], placed) == []


def test_epipolar_matches_tell_repeated_features_apart_by_the_poses():
    # 40 points seen by two cameras; each point's descriptor appears twice in the second photo: at the point's
    # image and at a decoy far from its epipolar line (a repeated floor tile). Matching by descriptors alone
    # cannot choose; the epipolar band leaves one candidate each.
    rng = np.random.default_rng(0)
    points = rng.uniform([-1, -1, 4], [1, 1, 6], (40, 3))
    r_i, t_i = np.eye(3), np.zeros(3)
    r_j, _ = pose(20.0)
    r_j = r_j @ pose(0.0)[0].T  # 20 degrees about the vertical
    t_j = np.array([-1.0, 0.0, 0.2])
    x_i = points[:, :2] / points[:, 2:]
    cam_j = points @ r_j.T + t_j
    x_j = cam_j[:, :2] / cam_j[:, 2:]
    desc = rng.normal(size=(40, 128))
    decoys = x_j + rng.choice([-1, 1], (40, 2)) * 0.3  # off every epipolar line by far more than the band
    xj_all, dj_all = np.r_[x_j, decoys], np.r_[desc + 0.01 * rng.normal(size=desc.shape), desc]
    e = loops.essential(r_i, t_i, r_j, t_j)
    m = loops.epipolar_matches(x_i, desc, xj_all, dj_all, e, max_dist=0.01)
    assert len(m) >= 35 and all(j == i for i, j in m)  # the true images, never the decoys (index i + 40)
    assert len(loops.epipolar_matches(x_i, desc, decoys, desc, e, max_dist=0.01)) <= 2  # decoys alone: ~none
    assert loops.epipolar_matches(x_i[:0], desc[:0], x_j, desc, e, 0.01).shape == (0, 2)
