"""`radiance poses` against ground truth: render a textured scene with `radiance synth`, pose its images,
align to the true cameras (Umeyama similarity) and print rotation and camera-centre errors.

    .venv/bin/python benchmarks/poses_accuracy.py [--scene NAME] [--views 60] [--res 400] [--rig hemisphere]

Pass: every view registers, median rotation error < 0.5 deg, median centre error < 1% of the camera
spread (mean distance of the true cameras from their centroid; no more than the camera-to-object
distance, so this is the stricter reading of "1% of the camera distance").

Measured 2026-12-12 (60 hemisphere views, 400 px, 16 spp, auto -> exhaustive matching, 2 shared cores):
table 0.059 deg / 0.13%, glossy 0.088 deg / 0.24%: PASS. thin, with a plain checker: all 60 register but
the model folds (a 12-fold symmetric cage on a periodic checker; only 14 of 60 cameras fit one similarity).
thin with the checker tinted by dead-leaves patches (now the scene's texture): no fold, 0.139 deg /
0.258%, but 54/60 register: the six lowest views (13-15 degrees of elevation) see the slab edge-on: FAIL.
Why (2026-12-16): the mapper places all 60, but those six hold ~800 SIFT keypoints against ~2500 for the
others and keep 0.03-0.16x the median observations at 3.5-13.5x the median reprojection error; with the
unreliable-view rule (radiance.poses.colmap_stages.drop_unreliable) off, one is flipped by 178 deg and the
others are 0.3-4.4 deg / 0.3-8% off, so dropping them is right. Tinting the ball's fine texture with large patches
added no keypoints in those views (795 against 796) and registered 55/60.
Then (2026-12-16, --scene thin --spp 16) the slab became a drum with a coarse dead-leaves band on its side,
for the low views to see: 0.2 deep, 56/60 (0.087 deg / 0.160%); 0.3 deep (the scene now), 58/60 (0.097
deg / 0.219%) and, with the band's discs coarser (r 8-160 texture px, the scene now), 58/60 (0.136 deg /
0.238%): still FAIL. The two left out, train_003 and train_020, stand 10.8 and 11.4 deg up with their
nearest views 24.5 and 15.4 deg away; with the unreliable-view rule off the mapper itself left out
train_003, train_011 and train_020 (57/60), so it is placement, not the rule, that fails there.
Then (2026-12-16, --spp 16, each from a fresh render): with the rule off the mapper placed all 60 but
train_003 5.4 deg and train_020 3.7 deg off: twelve identical rods matched the wrong rods. Each rod its
own colour (the scene now): 58/60, with the rule off 60/60 and the worst 1.6 deg off; COLMAP's guided
matching for exhaustive sets (the default now): 60/60, worst 0.9 deg. The whole benchmark on that code:
table 60/60 0.121 deg / 0.279% (max 0.454 deg), glossy 60/60 0.122 deg / 0.277%, thin 60/60 0.104 deg /
0.228% (max 0.890 deg), all PASS; room 59/60 with one view 55 deg off: FAIL, because its views all see
the room, so 92% of consecutive (random) photos matched and the set was taken for a walk (sequential
matching). With the neighbour test (radiance.poses.matching.sequence_evidence: in a walk the next photo is
the best match; here it was for 10% of the photos) room goes exhaustive: 60/60, 0.034 deg / 0.077% (max
0.215 deg), PASS, but matching took 400 s (guided, 1770 pairs that all overlap) against 30 s before.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from radiance.poses import PosesOptions, align_and_score, read_sparse_model, run_poses
from radiance.camera import from_transforms_frame

MAX_ROT_DEG, MAX_CENTRE_FRAC = 0.5, 0.01


def truth_cameras(folder: Path) -> dict:
    """name -> ground-truth Camera from every transforms*.json in a synth folder (by image file name)."""
    out = {}
    for f in sorted(folder.glob("transforms*.json")):
        meta = json.loads(f.read_text())
        for frame in meta["frames"]:
            path = Path(frame["file_path"])
            name = path.name if path.suffix else path.name + ".png"
            out[name] = from_transforms_frame(meta, frame)
    return out


def synth_images(folder: Path) -> list[Path]:
    """The rendered sRGB images of a synth folder (PNG files under images/, any depth)."""
    return sorted(p for p in (folder / "images").rglob("*.png"))


def check(scene: str, views: int, res: int, rig: str, work: Path, seed: int = 0, spp: int | None = None,
          opts: PosesOptions = PosesOptions()) -> dict:
    """Render, pose and score one synth dataset; returns the numbers (degrees, fractions)."""
    from radiance import synth

    data = work / "synth"
    synth.synthesize(scene, str(data), views=views, test_views=0, res=res, spp=spp, rig=rig, seed=seed)
    photos = work / "photos"
    photos.mkdir()
    for p in synth_images(data):
        shutil.copyfile(p, photos / p.name)
    r = run_poses(photos, work / "scene", opts)
    names, cams, _ = read_sparse_model(work / "scene" / "sparse" / "0")
    est = dict(zip(names, cams))
    rot, centre, dist = align_and_score(est, truth_cameras(data))
    return {"views": len(list(photos.iterdir())), "registered": len(r.names),
            "median_rot_deg": float(np.median(rot)), "max_rot_deg": float(rot.max()),
            "median_centre_frac": float(np.median(centre) / dist), "max_centre_frac": float(centre.max() / dist),
            "reproj_px": r.reproj_px, "seconds": dict(r.stage_seconds), "dropped": list(r.dropped),
            "off_5deg": int((rot > 5).sum())}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default=None, help="synth scene (default: every scene)")
    p.add_argument("--views", type=int, default=60)
    p.add_argument("--res", type=int, default=400)
    p.add_argument("--rig", default="hemisphere")
    p.add_argument("--spp", type=int, default=None, help="samples per pixel (default: the scene's own)")
    args = p.parse_args(argv)
    from radiance import backend

    backend.use_variant("cpu")
    from radiance import synth

    scenes = [args.scene] if args.scene else [name for name, _ in synth.list_scenes()]
    ok = True
    for scene in scenes:
        with tempfile.TemporaryDirectory() as tmp:
            m = check(scene, args.views, args.res, args.rig, Path(tmp), spp=args.spp)
        good = (m["registered"] == m["views"] and m["median_rot_deg"] < MAX_ROT_DEG
                and m["median_centre_frac"] < MAX_CENTRE_FRAC)
        ok &= good
        print(f"{scene:12s} registered {m['registered']}/{m['views']}  rotation median {m['median_rot_deg']:.3f} "
              f"max {m['max_rot_deg']:.3f} deg  centre median {100 * m['median_centre_frac']:.3f}% max "
              f"{100 * m['max_centre_frac']:.3f}% of camera spread  reproj {m['reproj_px']:.2f} px  "
              f"off by >5 deg {m['off_5deg']}  dropped {m['dropped']}  "
              f"{'PASS' if good else 'FAIL'}", flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
