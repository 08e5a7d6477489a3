"""Time each `radiance poses` stage on the beer capture (71 frames of a walk, 720x1280) on this machine.

    .venv/bin/python benchmarks/poses_speed.py [--photos DIR] [--configs 1600:8192:sequential ...]

Each config is MAX_SIZE:MAX_FEATURES:MATCHER; every run starts over (--force) in a temporary folder and
prints stage times, how many photos registered, the largest turn between consecutive photos (a fold
shows as ~170 degrees; a walk never turns more than 60) and how far its poses are from the first
config's (median rotation difference and centre difference as % of the camera spread, after a
similarity alignment): the first config is the full-resolution reference.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from radiance.poses import PosesOptions, align_and_score, read_sparse_model, run_poses

DEFAULT_CONFIGS = ["1600:8192:sequential", "1024:8192:sequential", "800:8192:sequential",
                   "640:8192:sequential", "800:4096:sequential", "1600:8192:exhaustive"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--photos", default=str(Path(__file__).resolve().parents[2] / "shared/data/beer/images"))
    p.add_argument("--configs", nargs="+", default=DEFAULT_CONFIGS)
    args = p.parse_args(argv)
    rows, reference = [], None
    for cfg in args.configs:
        size, feats, matcher = cfg.split(":")
        opts = PosesOptions(matcher=matcher, max_size=int(size), max_features=int(feats), force=True)
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            try:
                r = run_poses(args.photos, Path(tmp) / "scene", opts)
            except Exception as exc:  # a config that fails to register enough photos is a result too
                rows.append((cfg, f"failed: {exc}"))
                print(f"{cfg}: failed: {exc}", file=sys.stderr)
                continue
            total = time.perf_counter() - t
            names, cams, _ = read_sparse_model(Path(tmp) / "scene" / "sparse" / "0")
        poses = dict(zip(names, cams))
        reference = poses if reference is None else reference
        rot, centre, spread = align_and_score(poses, reference)
        st = dict(r.stage_seconds)
        line = (f"{cfg:24s} registered {len(r.names):3d}/{r.found}  max turn {r.jumps_deg.max():6.1f} deg  "
                f"folds {len(r.folds())}  vs first: {np.median(rot):.2f} deg {100 * np.median(centre) / spread:.2f}%  "
                + "  ".join(f"{s} {st.get(s, 0):5.1f}" for s in
                                                      ("features", "match", "map", "undistort", "write"))
                + f"  total {total:5.1f} s")
        rows.append((cfg, line))
        print(line, flush=True)
    print("\nsummary")
    for _, line in rows:
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
