"""Pure parts: radiance.poses.model (binary model reader, LLFF bounds, rotation jumps), alignment
(Umeyama), photos (photo checks), matching and summary.

The COLMAP model is written here in COLMAP's documented text format and converted to binary by pycolmap
in a child process (pycolmap never enters the test process: imported before Pillow, it breaks PNG writing).
"""

import math
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from radiance.camera import look_at
from radiance.errors import InputError
from radiance.files import check_writable
from radiance.poses import PosesResult, alignment, format_summary, matching, photos
from radiance.poses import model as colmap_model


def rotation_to_quat_wxyz(r):
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method, w >= 0 branch suffices here)."""
    w = math.sqrt(max(0.0, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    return np.array([w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)])


def synthetic_scene(n_cams=6, n_pts=200, seed=0):
    """Cameras on an arc looking at a point cloud: COLMAP (R, t) per camera, points (P, 3), visibility."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-1, 1, (n_pts, 3))
    cams = []
    for k in range(n_cams):
        a = 0.3 * k
        eye = np.array([5 * math.cos(a), 5 * math.sin(a), 1.0 + 0.1 * k])
        c2w = look_at(eye, [0, 0, 0])
        r = c2w[:3, :3].T
        cams.append((r, -r @ c2w[:3, 3]))
    vis = rng.uniform(size=(n_pts, n_cams)) < 0.6  # which camera sees which point
    return cams, pts, vis


def write_binary_model(tmp_path, cams, pts, vis, w=64, h=48, f=70.0):
    """Write the scene as a COLMAP text model (one PINHOLE camera) and convert it to .bin with pycolmap."""
    txt, binary = tmp_path / "txt", tmp_path / "bin"
    txt.mkdir()
    binary.mkdir()
    (txt / "cameras.txt").write_text(f"1 PINHOLE {w} {h} {f} {f} {w / 2} {h / 2}\n")
    lines = []
    for k, (r, t) in enumerate(cams):
        q = rotation_to_quat_wxyz(r)
        obs = " ".join(f"1.0 1.0 {p + 1}" for p in np.flatnonzero(vis[:, k]))
        # image ids in reverse name order, so the reader's sorting by name is exercised
        lines += [f"{len(cams) - k} {' '.join(map(str, q))} {' '.join(map(str, t))} 1 img_{k:02d}.png", obs]
    (txt / "images.txt").write_text("\n".join(lines) + "\n")
    pl = []
    for p in range(len(pts)):
        track = []
        for k in np.flatnonzero(vis[p]):
            idx = int(np.flatnonzero(vis[:, k]).tolist().index(p))
            track += [str(len(cams) - k), str(idx)]
        pl.append(f"{p + 1} {' '.join(map(str, pts[p]))} 128 128 128 0.5 {' '.join(track)}")
    (txt / "points3D.txt").write_text("\n".join(pl) + "\n")
    code = "import PIL.Image, pycolmap, sys; pycolmap.Reconstruction(sys.argv[1]).write_binary(sys.argv[2])"
    subprocess.run([sys.executable, "-c", code, str(txt), str(binary)], check=True, capture_output=True)
    return binary


def llff_reference_rows(cams, pts, vis, w, h, f):
    """LLFF imgs2poses.py (pose_utils.load_colmap_data + save_poses), written out from its definition.

    c2w = inverse of [R | t]; the pose is c2w[:3, :4] with [h, w, f] appended as a 5th column, then columns
    reordered [x, y, z] -> [y, x, -z] (LLFF's [down, right, back]); depth of a point = dot(point - centre,
    -back); near/far = 0.1 and 99.9 percentiles over the points the image sees; one row per image, by name.
    """
    rows = []
    for k, (r, t) in enumerate(cams):  # names img_00 .. img_NN are already in sorted order
        w2c = np.concatenate([np.concatenate([r, t.reshape(3, 1)], 1), [[0, 0, 0, 1.0]]], 0)
        c2w = np.linalg.inv(w2c)
        pose = np.concatenate([c2w[:3, :4], np.array([h, w, f]).reshape(3, 1)], 1)
        pose = np.concatenate([pose[:, 1:2], pose[:, 0:1], -pose[:, 2:3], pose[:, 3:4], pose[:, 4:5]], 1)
        zs = np.sum(-(pts[vis[:, k]] - pose[:, 3]) * pose[:, 2], axis=1)
        rows.append(np.concatenate([pose.ravel(), [np.percentile(zs, 0.1), np.percentile(zs, 99.9)]]))
    return np.array(rows)


def test_read_sparse_model_and_llff_bounds_match_reference(tmp_path):
    cams, pts, vis = synthetic_scene()
    d = write_binary_model(tmp_path, cams, pts, vis)
    names, cameras, points = colmap_model.read_sparse_model(d)
    assert names == [f"img_{k:02d}.png" for k in range(len(cams))]
    np.testing.assert_allclose(points, pts, atol=1e-12)
    for (r, t), cam in zip(cams, cameras):
        np.testing.assert_allclose(cam.cam_from_world[:3, :3], r, atol=1e-9)
        np.testing.assert_allclose(cam.cam_from_world[:3, 3], t, atol=1e-9)
        assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height) == (70, 70, 32, 24, 64, 48)
    rows = colmap_model.llff_poses_bounds(colmap_model.load_sparse_model(d))
    np.testing.assert_allclose(rows, llff_reference_rows(cams, pts, vis, 64, 48, 70.0), atol=1e-9)
    # SCENE/sparse/0 layout is found from SCENE too
    (tmp_path / "scene" / "sparse").mkdir(parents=True)
    d.rename(tmp_path / "scene" / "sparse" / "0")
    assert colmap_model.read_sparse_model(tmp_path / "scene")[0] == names


def test_read_sparse_model_refuses_missing_and_distorted(tmp_path):
    with pytest.raises(InputError, match="holds no COLMAP model"):
        colmap_model.read_sparse_model(tmp_path)
    cams, pts, vis = synthetic_scene(n_cams=2, n_pts=5)
    d = write_binary_model(tmp_path, cams, pts, vis)
    # patch the camera model id (int32 at byte 12 of cameras.bin) from PINHOLE (1) to OPENCV (4)
    data = bytearray((d / "cameras.bin").read_bytes())
    data[12:16] = (4).to_bytes(4, "little")
    (d / "cameras.bin").write_bytes(bytes(data))
    with pytest.raises(InputError):  # OPENCV has 8 params: the file reads as distorted or truncated
        colmap_model.read_sparse_model(d)


def test_rotation_jumps_flag_a_fold():
    from radiance.camera import Camera, orbit_poses

    poses = orbit_poses([0, 0, 0], 4.0, 20.0, 12)  # 30 degrees apart
    poses[6] = poses[0]  # a fold: photo 6 placed on the opposite side
    cams = [Camera(p, 50, 50, 32, 32, 64, 64) for p in poses]
    jumps = colmap_model.consecutive_rotation_jumps(cams)
    assert jumps.shape == (11,)
    assert np.all(jumps[[0, 1, 2, 3, 4, 7, 8, 9, 10]] < 31)
    assert jumps[5] > 60 and jumps[6] > 60


def test_umeyama_recovers_similarity_and_pose_errors_vanish():
    from radiance.camera import Camera, orbit_poses

    truth = [Camera(p, 50, 50, 32, 32, 64, 64) for p in orbit_poses([0.2, 0, 0], 3.0, 30.0, 10)]
    # the same cameras in another world frame: x_est = s R x_true + t
    a = 0.7
    r = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    s, t = 0.37, np.array([1.0, -2.0, 0.5])
    est = []
    for c in truth:
        m = np.eye(4)
        m[:3, :3] = r @ c.world_from_cam[:3, :3]
        m[:3, 3] = s * r @ c.center + t
        est.append(Camera(m, 50, 50, 32, 32, 64, 64))
    s2, r2, t2 = alignment.umeyama(np.stack([c.center for c in est]), np.stack([c.center for c in truth]))
    assert s2 == pytest.approx(1 / s)
    np.testing.assert_allclose(r2, r.T, atol=1e-9)
    rot, centre, dist = alignment.pose_errors(est, truth)
    assert rot.max() < 1e-6 and centre.max() < 1e-9
    assert dist == pytest.approx(3.0 * math.cos(math.radians(30.0)))  # circle radius at 30 deg elevation
    # a 1-degree twist of one camera shows up as exactly that rotation error
    m = est[3].world_from_cam.copy()
    tw = math.radians(1.0)
    m[:3, :3] = m[:3, :3] @ np.array([[1, 0, 0], [0, math.cos(tw), -math.sin(tw)], [0, math.sin(tw), math.cos(tw)]])
    est[3] = Camera(m, 50, 50, 32, 32, 64, 64)
    rot, _, _ = alignment.pose_errors(est, truth)
    assert rot[3] == pytest.approx(1.0, abs=1e-6)


def _jpeg(path, size=(40, 30), exif_orientation=None):
    rng = np.random.default_rng(len(str(path)))
    im = Image.fromarray(rng.integers(0, 255, (size[1], size[0], 3), dtype=np.uint8))
    if exif_orientation:
        exif = Image.Exif()
        exif[0x0112] = exif_orientation
        im.save(path, exif=exif)
    else:
        im.save(path)
    return path


def test_list_photo_files_checks_before_work(tmp_path):
    with pytest.raises(InputError, match="empty"):
        photos.list_photo_files(tmp_path)
    with pytest.raises(InputError, match="not a folder"):
        photos.list_photo_files(tmp_path / "missing")
    for k in range(3):
        _jpeg(tmp_path / f"{k}.jpg")
    (tmp_path / "notes.txt").write_text("hi")
    with pytest.raises(InputError, match="only 3 photos"):
        photos.list_photo_files(tmp_path)
    for k in range(3, 6):
        _jpeg(tmp_path / f"{k}.JPG")
    files, ignored = photos.list_photo_files(tmp_path)
    assert [f.name for f in files] == ["0.jpg", "1.jpg", "2.jpg", "3.JPG", "4.JPG", "5.JPG"]
    assert ignored == ["notes.txt"]


def test_check_writable(tmp_path):
    check_writable(tmp_path / "new" / "scene")
    assert not (tmp_path / "new").exists()  # the check creates nothing; the stage makes the folder later
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="cannot write"):
        check_writable(tmp_path / "file" / "scene")


def test_open_photo_truncated_exif_and_sizes(tmp_path):
    good = _jpeg(tmp_path / "a.jpg", size=(40, 30))
    data = good.read_bytes()
    (tmp_path / "cut.jpg").write_bytes(data[: len(data) // 2])
    with pytest.raises(OSError):
        photos.open_photo(tmp_path / "cut.jpg")
    rotated = photos.open_photo(_jpeg(tmp_path / "r.jpg", size=(30, 40), exif_orientation=6))
    assert rotated.size == (40, 30) and rotated.orientation == 6
    plain = photos.open_photo(good)
    photos.check_sizes([plain, rotated])
    odd = photos.open_photo(_jpeg(tmp_path / "odd.jpg", size=(50, 30)))
    with pytest.raises(InputError, match=r"odd.jpg \(50x30\) are not; remove those, or resize or crop them to 40x30"):
        photos.check_sizes([plain, rotated, plain, odd])


def test_working_copy_turns_exif_rotated_photo_upright_and_leaves_input(tmp_path):
    src = _jpeg(tmp_path / "r.png", size=(30, 40))  # PNG: lossless, so pixels can be compared exactly
    exif = Image.Exif()
    exif[0x0112] = 6  # "rotate 90 degrees clockwise to display"
    pixels = np.asarray(Image.open(src))
    Image.fromarray(pixels).save(src, exif=exif)
    before = src.read_bytes()
    dst = tmp_path / "out" / "r.png"
    dst.parent.mkdir()
    photos.stage_working_copy(photos.open_photo(src), dst)
    up = np.asarray(Image.open(dst))
    np.testing.assert_array_equal(up, np.rot90(pixels, k=-1))  # clockwise turn
    assert src.read_bytes() == before


def test_pose_errors_alignment_ignores_one_misplaced_camera():
    from radiance.camera import Camera, look_at, orbit_poses

    truth = [Camera(p, 50, 50, 32, 32, 64, 64) for p in orbit_poses([0, 0, 0], 3.0, 30.0, 12)]
    est = list(truth)
    est[4] = Camera(look_at([0.5, -2.0, 3.5], [0, 0, 0]), 50, 50, 32, 32, 64, 64)  # badly misplaced
    rot, centre, _ = alignment.pose_errors(est, truth)
    good = np.arange(12) != 4
    assert rot[good].max() < 1e-6 and centre[good].max() < 1e-9
    assert rot[4] > 10 and centre[4] > 1


def _result(jumps, fraction, matcher="sequential", neighbour=1.0):
    from pathlib import Path

    names = tuple(f"{k:04d}.jpg" for k in range(len(jumps) + 1))
    return PosesResult(Path("scene"), len(names), (), (), names, (), (), matcher, 100, 0.5,
                       np.ones((len(names), 2)), np.asarray(jumps, dtype=float), (("map", 1.0),),
                       sequence_fraction=fraction, neighbour_fraction=neighbour)


def test_summary_warns_of_folds_only_in_sequences():
    folded = _result([9.0, 175.0, 8.0] + [9.0] * 20, fraction=1.0, matcher="exhaustive")
    assert folded.folds() == [("0001.jpg", "0002.jpg", 175.0)]
    text = format_summary(folded)
    assert "warning: 0001.jpg -> 0002.jpg turns 175 deg" in text and "--matcher sequential" in text
    unordered = _result([9.0, 175.0, 8.0] + [9.0] * 20, fraction=0.3, matcher="exhaustive")
    assert "turns" not in format_summary(unordered)
    all_overlapping = _result([9.0, 175.0, 8.0] + [9.0] * 20, fraction=1.0, matcher="exhaustive", neighbour=0.1)
    assert "turns" not in format_summary(all_overlapping)
    assert "warning" not in format_summary(_result([9.0] * 23, fraction=1.0))


def test_sequence_evidence_tells_a_walk_from_photos_that_all_overlap():
    n, rng = 40, np.random.default_rng(0)
    # a walk: inliers fall with the distance between frames
    walk = {(i, j): int(300 / (j - i)) for i in range(n) for j in range(i + 1, min(n, i + 11))}
    consecutive, neighbour = matching.sequence_evidence(n, walk, 15, 10)
    assert consecutive == 1.0 and neighbour == 1.0 and matching.is_sequence(consecutive, neighbour)
    # unordered views that all overlap (inside a room): every pair verified, inliers unrelated to names
    room = {(i, j): int(rng.integers(50, 300)) for i in range(n) for j in range(i + 1, n)}
    consecutive, neighbour = matching.sequence_evidence(n, room, 15, 10)
    assert consecutive == 1.0 and neighbour < 0.3 and not matching.is_sequence(consecutive, neighbour)
    # an unordered set of an object: few consecutive pairs match
    sparse = {k: v for k, v in room.items() if rng.random() < 0.3}
    assert not matching.is_sequence(*matching.sequence_evidence(n, sparse, 15, 10))
    assert matching.sequence_evidence(1, {}, 15, 10) == (0.0, 0.0)


def test_summary_says_what_closing_the_loops_did():
    from dataclasses import replace

    from radiance.poses.loops import LoopCounts

    walk = _result([9.0] * 23, fraction=1.0)
    assert "loops:" not in format_summary(walk)  # none sought
    closed = format_summary(replace(walk, loops=LoopCounts(61, 56, 0, 0, True)))
    assert ("loops:          56 of 61 pairs between the walk's passes agree with its poses: mapped again with "
            "them") in closed
    both = format_summary(replace(walk, loops=LoopCounts(61, 56, 9, 8, True)))
    assert ("56 of 61 pairs between the walk's passes and 8 of 9 pairs across its gaps (matched under their poses) "
            "agree with its poses: mapped again with them") in both
    assert "the walk's first mapping is kept" in format_summary(replace(walk, loops=LoopCounts(61, 56, 0, 0, False)))
