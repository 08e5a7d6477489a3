"""The pycolmap calls of ``radiance poses``, each run inside a child process:
``python -m radiance.poses.colmap_stages STAGE ARGS.json RESULT.json`` (started by ``stage_runner``).

A child keeps glog's hundreds of lines out of the user's terminal (they go to SCENE/colmap/log.txt), a
COLMAP crash out of the user's process, and pycolmap out of any process that later writes PNGs with Pillow
(pycolmap imported first corrupts Pillow's PNG encoder's heap). Stages: features (SIFT, one shared
SIMPLE_RADIAL camera by default, longest side ``max_size``), match (see ``matching``), map (incremental,
init_min_tri_angle 4 as LLFF, unreliable views dropped), undistort (PINHOLE).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from radiance.files import write_text
from radiance.poses import bridge as bridging
from radiance.poses import loops as closing
from radiance.poses.matching import is_sequence, sequence_evidence


def features(a: dict) -> dict:
    """SIFT features of ``a["names"]`` in ``a["image_dir"]`` into the database ``a["database"]``."""
    import pycolmap

    opts = pycolmap.FeatureExtractionOptions()
    opts.max_image_size = a["max_size"]
    opts.sift.max_num_features = a["max_features"]
    opts.num_threads = a["num_threads"]
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = a["camera_model"]
    mode = pycolmap.CameraMode.SINGLE if a["single_camera"] else pycolmap.CameraMode.PER_IMAGE
    pycolmap.extract_features(a["database"], a["image_dir"], image_names=a["names"], camera_mode=mode,
                              reader_options=reader, extraction_options=opts)
    return {}


def verified_inliers(database: str, names: list[str]) -> dict[tuple[int, int], int]:
    """(i, j), i < j (positions in ``names``) -> verified inliers of every pair in a COLMAP database."""
    import pycolmap

    db = pycolmap.Database.open(database)
    try:
        index = {im.image_id: names.index(im.name) for im in db.read_all_images()}
        pair_ids, counts = db.read_two_view_geometry_num_inliers()
        inliers = {}
        for pid, k in zip(pair_ids, counts):
            i, j = sorted(index[a] for a in pycolmap.pair_id_to_image_pair(pid))
            inliers[(i, j)] = int(k)
    finally:
        db.close()
    return inliers


def clear_matches(database: str) -> None:
    """Forget every match and verified pair geometry in a COLMAP database (features stay)."""
    import pycolmap

    db = pycolmap.Database.open(database)
    try:
        db.clear_matches()
        db.clear_two_view_geometries()
    finally:
        db.close()


def match(a: dict) -> dict:
    """Sequential matching inside a window of ``overlap`` neighbours (no quadratic jumps: see
    ``radiance.poses.matching``), then exhaustive matching when the photos are not a sequence."""
    import pycolmap

    clear_matches(a["database"])  # a rerun with other settings matches every pair again
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = a["num_threads"]
    used = a["matcher"]
    if used in ("auto", "sequential"):
        pairing = pycolmap.SequentialPairingOptions()
        pairing.overlap = a["overlap"]
        pairing.quadratic_overlap = False
        pycolmap.match_sequential(a["database"], matching_options=matching, pairing_options=pairing)
        if used == "auto":
            consecutive, neighbour = sequence_evidence(len(a["names"]), verified_inliers(a["database"], a["names"]),
                                                       a["min_inliers"], a["overlap"])
            used = "sequential" if is_sequence(consecutive, neighbour) else "exhaustive"
            print(f"RADIANCE consecutive photos matched: {consecutive:.0%}, best match the next or previous "
                  f"photo: {neighbour:.0%} -> {used}", file=sys.stderr, flush=True)
    if used == "exhaustive":  # unguided, the pairs already matched above are skipped by COLMAP
        if a["guided"]:  # guided: every pair again, each under its verified geometry (PosesOptions.guided)
            clear_matches(a["database"])
            matching.guided_matching = True
        pycolmap.match_exhaustive(a["database"], matching_options=matching)
    inliers = verified_inliers(a["database"], a["names"])
    consecutive, neighbour = sequence_evidence(len(a["names"]), inliers, a["min_inliers"], a["overlap"])
    breaks = bridging.chain_breaks(len(a["names"]), inliers, a["min_inliers"]) if used == "sequential" else []
    return {"matcher": used, "sequence_fraction": consecutive, "neighbour_fraction": neighbour,
            "breaks": [a["names"][b] for b in breaks]}


def mapping(a: dict) -> dict:
    """Incremental mapping into ``a["out"]``/<k>; every model's folder, photo names, points and error."""
    import pycolmap

    opts = pycolmap.IncrementalPipelineOptions()
    opts.mapper.init_min_tri_angle = a["init_min_tri_angle"]
    opts.multiple_models = True
    opts.min_model_size = 3  # report small separate models by name instead of silently dropping them
    opts.num_threads = a["num_threads"]
    opts.random_seed = a["seed"]
    opts.extract_colors = False
    out = Path(a["out"])
    out.mkdir(parents=True, exist_ok=True)
    recs = pycolmap.incremental_mapping(a["database"], a["image_dir"], str(out), options=opts)
    dropped = []
    if recs:
        k, rec = max(recs.items(), key=lambda kv: kv[1].num_reg_images())
        dropped = drop_unreliable(rec, a["unreliable_error_ratio"])
        if dropped:
            rec.write_binary(str(out / str(k)))
    models = []
    for k, rec in sorted(recs.items()):
        names = sorted(im.name for im in rec.images.values() if im.has_pose)
        models.append({"dir": str(out / str(k)), "names": names, "points": rec.num_points3D(),
                       "reproj": float(rec.compute_mean_reprojection_error())})
    return {"models": sorted(models, key=lambda m: -len(m["names"])), "dropped": dropped}


def drop_unreliable(rec, error_ratio: float) -> list[str]:
    """Deregister images the mapper placed on little, badly fitting evidence; returns their names.

    Measured: a misplaced view (50-58 degrees off the truth, in a rendered orbit at 640 px) kept 0.13x
    the median image's observations at 5.5x the median image's reprojection error; correctly placed
    views of the beer walk and the renders stay within 1.7x the error (some at 0.2x the observations).
    So: dropped when the median error is over ``error_ratio`` (3, stage_chain.UNRELIABLE_ERROR_RATIO) x the
    typical one AND it keeps under half the typical observations.
    """
    stats = {}
    for im in rec.images.values():
        if im.has_pose:
            errs = [rec.points3D[p.point3D_id].error for p in im.points2D if p.has_point3D()]
            stats[im.image_id] = (len(errs), float(np.median(errs)) if errs else np.inf)
    if len(stats) < 3:
        return []
    obs_med = np.median([n for n, _ in stats.values()])
    err_med = np.median([e for _, e in stats.values()])
    bad = [i for i, (n, e) in stats.items() if e > error_ratio * err_med and n < 0.5 * obs_med]
    names = []
    for i in bad:
        names.append(rec.images[i].name)
        rec.deregister_frame(rec.images[i].frame_id)
    return sorted(names)


def bridge(a: dict) -> dict:
    """Bridge the gaps the sequential pass left (see ``radiance.poses.bridge``) in a copy of the database.

    a: database, names, models (the first mapping's model folders, largest first), min_inliers, near,
    out_database. The copy gets every seam photo matched with every other photo and every pair that
    reaches across a seam matched again (with its two-view rotation); the pairs the first
    mapping's poses do not vouch for are deleted from it. Returns the seams (photo names, turn, pairs)
    and the pair counts."""
    names, n = a["names"], len(a["names"])
    copy_database(a["database"], a["out_database"])
    inliers = verified_inliers(a["out_database"], names)
    model_of, rotations = first_poses(a["models"], names)
    segs = bridging.segments(n, bridging.chain_breaks(n, inliers, a["min_inliers"]), model_of)
    pairs = bridging.bridge_pairs(n, segs, {p for p, k in inliers.items() if k > 0}, a["near"])
    ids = image_ids(a["out_database"])
    found = match_pairs(a["out_database"], names, pairs, ids, "bridge_pairs.txt", a["num_threads"])
    keep, seams = bridging.judge_pairs(segs, rotations, found, a["near"])
    forget_pairs(a["out_database"], [(names[i], names[j]) for i, j in found if (i, j) not in keep], ids)
    return {"seams": [[names[m.a], names[m.b], m.turn_deg, m.pairs] for m in seams], "matched": len(pairs),
            "verified": sum(k >= a["min_inliers"] for k, _ in found.values()), "kept": len(keep)}


def loops(a: dict) -> dict:
    """Match a mapped walk's loop pairs and the pairs across its gaps (``radiance.poses.loops``) in a copy
    of the database.

    a: database, names, model (the mapping's largest model folder), pairs and seam_pairs (positions in
    names), min_inliers, out_database. Loop pairs are matched as any pair; pairs across a gap under the
    epipolar geometry of the model's poses. The pairs whose two-view rotation the poses do not vouch for
    are deleted from the copy. Returns the pair counts."""
    names = a["names"]
    copy_database(a["database"], a["out_database"])
    rotations, translations, cameras = model_poses(a["model"], names)
    ids = image_ids(a["out_database"])
    pairs, seam_pairs = [tuple(p) for p in a["pairs"]], [tuple(p) for p in a["seam_pairs"]]
    found = match_pairs(a["out_database"], names, pairs, ids, "loop_pairs.txt", a["num_threads"]) if pairs else {}
    across = match_under_poses(a["out_database"], names, seam_pairs, ids, rotations, translations, cameras)
    keep = closing.agreeing_pairs(rotations, found, a["min_inliers"])
    keep_across = closing.agreeing_pairs(rotations, across, a["min_inliers"])
    kept = keep | keep_across
    forget_pairs(a["out_database"], [(names[i], names[j]) for i, j in [*found, *across] if (i, j) not in kept], ids)
    return {"matched": len(pairs), "kept": len(keep), "seam_matched": len(seam_pairs), "seam_kept": len(keep_across)}


def model_poses(model_dir: str, names: list[str]) -> tuple[dict, dict, dict]:
    """Photo (position in ``names``) -> (3, 3) cam_from_world rotation, -> (3,) translation, -> its
    pycolmap Camera, for the photos the model in ``model_dir`` places."""
    import pycolmap

    index = {name: i for i, name in enumerate(names)}
    rec = pycolmap.Reconstruction(model_dir)
    rotations, translations, cameras = {}, {}, {}
    for im in rec.images.values():
        if im.has_pose and im.name in index:
            pose = im.cam_from_world()
            rotations[index[im.name]] = np.asarray(pose.rotation.matrix())
            translations[index[im.name]] = np.asarray(pose.translation)
            cameras[index[im.name]] = rec.cameras[im.camera_id]
    return rotations, translations, cameras


def match_under_poses(database: str, names: list[str], pairs: list[tuple[int, int]], ids: dict[str, int],
                      rotations: dict, translations: dict, cameras: dict) -> dict:
    """Match ``pairs`` along the epipolar lines their poses give (``loops.epipolar_matches``), verify each
    (an essential matrix, with its relative pose) and write both into the database in place of what it
    held; (i, j) -> (inliers, cam_j_from_cam_i or None)."""
    import pycolmap

    options = pycolmap.TwoViewGeometryOptions()
    options.compute_relative_pose = True
    db = pycolmap.Database.open(database)
    out = {}
    try:
        for i, j in pairs:
            a, b = ids[names[i]], ids[names[j]]
            k_i, k_j = (np.asarray(db.read_keypoints(x)[:, :2], np.float64) for x in (a, b))
            d_i, d_j = (np.asarray(db.read_descriptors(x).data, np.float32) for x in (a, b))
            e = closing.essential(rotations[i], translations[i], rotations[j], translations[j])
            px = closing.SEAM_EPIPOLAR_PX / cameras[i].mean_focal_length()
            matches = closing.epipolar_matches(np.asarray(cameras[i].cam_from_img(k_i)), d_i,
                                               np.asarray(cameras[j].cam_from_img(k_j)), d_j, e, px)
            geometry = pycolmap.estimate_calibrated_two_view_geometry(cameras[i], k_i, cameras[j], k_j, matches,
                                                                     options)
            db.delete_matches(a, b)
            db.delete_two_view_geometry(a, b)
            db.write_matches(a, b, matches)
            db.write_two_view_geometry(a, b, geometry)
            rel = geometry.cam2_from_cam1
            out[(i, j)] = (len(geometry.inlier_matches), None if rel is None else np.asarray(rel.rotation.matrix()))
    finally:
        db.close()
    return out


def match_pairs(database: str, names: list[str], pairs: list[tuple[int, int]], ids: dict[str, int], list_name: str,
                num_threads: int) -> dict[tuple[int, int], tuple[int, np.ndarray | None]]:
    """Match and verify ``pairs`` (again: their old matches are deleted first, as COLMAP skips matched pairs),
    listed in the file ``list_name`` beside the database; (i, j) -> (inliers, cam_j_from_cam_i or None)."""
    import pycolmap

    forget_pairs(database, [(names[i], names[j]) for i, j in pairs], ids)
    pairs_file = Path(database).with_name(list_name)
    write_text(pairs_file, "".join(f"{names[i]} {names[j]}\n" for i, j in pairs))
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = num_threads
    pairing = pycolmap.ImportedPairingOptions()
    pairing.match_list_path = str(pairs_file)
    verification = pycolmap.TwoViewGeometryOptions()
    verification.compute_relative_pose = True  # cam2_from_cam1: what each pair is judged by
    pycolmap.match_image_pairs(database, matching_options=matching, pairing_options=pairing,
                               verification_options=verification)
    return read_pair_rotations(database, names, pairs, ids)


def copy_database(src: str, dst: str) -> None:
    """A consistent copy of the SQLite database ``src`` (its write-ahead log included) at ``dst``."""
    import sqlite3
    from contextlib import closing

    Path(dst).unlink(missing_ok=True)
    with closing(sqlite3.connect(src)) as source, closing(sqlite3.connect(dst)) as target:
        source.backup(target)


def first_poses(model_dirs: list[str], names: list[str]) -> tuple[list[int | None], dict[int, np.ndarray]]:
    """Per photo (``names`` order) the index of the largest model placing it (None: none does), and
    photo -> (3, 3) cam_from_world rotation in that model's frame."""
    import pycolmap

    model_of: list[int | None] = [None] * len(names)
    rotations = {}
    index = {name: i for i, name in enumerate(names)}
    for k, d in enumerate(model_dirs):
        for im in pycolmap.Reconstruction(d).images.values():
            i = index.get(im.name)
            if im.has_pose and i is not None and model_of[i] is None:
                model_of[i] = k
                rotations[i] = np.asarray(im.cam_from_world().rotation.matrix())
    return model_of, rotations


def read_pair_rotations(database: str, names: list[str], pairs: list[tuple[int, int]],
                        ids: dict[str, int]) -> dict[tuple[int, int], tuple[int, np.ndarray | None]]:
    """(i, j) -> (verified inliers, cam_j_from_cam_i (3, 3) or None) of ``pairs`` in the database."""
    import pycolmap

    db = pycolmap.Database.open(database)
    out = {}
    try:
        for i, j in pairs:
            a, b = ids[names[i]], ids[names[j]]
            if not db.exists_two_view_geometry(a, b):
                continue
            g = db.read_two_view_geometry(a, b)  # given in the order asked for (a -> b)
            rel = g.cam2_from_cam1
            out[(i, j)] = (len(g.inlier_matches), None if rel is None else np.asarray(rel.rotation.matrix()))
    finally:
        db.close()
    return out


def image_ids(database: str) -> dict[str, int]:
    """Photo name -> COLMAP image id in the database."""
    import pycolmap

    db = pycolmap.Database.open(database)
    try:
        return {im.name: im.image_id for im in db.read_all_images()}
    finally:
        db.close()


def forget_pairs(database: str, pairs: list[tuple[str, str]], ids: dict[str, int]) -> None:
    """Delete the matches and verified geometry of ``pairs`` (photo names) from the database."""
    import pycolmap

    db = pycolmap.Database.open(database)
    try:
        for a, b in pairs:
            db.delete_matches(ids[a], ids[b])
            db.delete_two_view_geometry(ids[a], ids[b])
    finally:
        db.close()


def undistort(a: dict) -> dict:
    """Undistort the model ``a["model"]`` to PINHOLE: ``a["out"]``/images and ``a["out"]``/sparse."""
    import pycolmap

    pycolmap.undistort_images(a["out"], a["model"], a["image_dir"], num_threads=a["num_threads"])
    return {}


STAGES = {"features": features, "match": match, "map": mapping, "bridge": bridge, "loops": loops,
          "undistort": undistort}


def main(argv: list[str]) -> int:
    """``STAGE ARGS.json RESULT.json``: run STAGE on the arguments, write its result as JSON."""
    stage, args_path, result_path = argv
    result = STAGES[stage](json.loads(Path(args_path).read_text()))
    write_text(result_path, json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
