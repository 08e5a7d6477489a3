"""Time `radiance poses` on the beer walk (71 frames, 720x1280) and on its gap stand-ins, on this machine.

    .venv/bin/python benchmarks/poses_speed.py [--photos DIR] [--cases full gap43 gap60 gap43_1080] [--size WxH]
    .venv/bin/python benchmarks/poses_speed.py --configs 1600:8192:sequential 1024:8192:sequential ...

Cases (default): full (all 71 frames), gap43 (without 0031-0034: one 43-degree turn between consecutive
photos), gap60 (without 0030-0036: 60 degrees), gap43_1080 (gap43 scaled up to 1080x1920, a phone's
size). --size scales every case's photos (e.g. 360x640 for a quick look). Each case starts over in a
temporary folder and prints: photos placed, whether the summary warns of a fold, the largest rotation
difference from the same photos in the full walk's model (after a similarity alignment; the full case
runs first), the seconds of each stage, and the CPU seconds used (a shared machine's wall time is also
others' work; with 2 cores an idle machine takes at least half the CPU time).

--configs sweeps MAX_SIZE:MAX_FEATURES:MATCHER on the full walk instead: photos placed, the largest turn
between consecutive photos (a fold shows as ~170 degrees) and the distance of its poses from the first
config's (median rotation and centre difference, % of the camera spread), the first being the reference.
"""

from __future__ import annotations

import argparse
import datetime
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

from radiance.poses import PosesOptions, align_and_score, format_summary, read_sparse_model, run_poses

BEER = Path(__file__).resolve().parents[2] / "shared/data/beer/images"
CASES = {"full": (range(71), None), "gap43": ([i for i in range(71) if not 31 <= i <= 34], None),
         "gap60": ([i for i in range(71) if not 30 <= i <= 36], None),
         "gap43_1080": ([i for i in range(71) if not 31 <= i <= 34], (1080, 1920))}
STAGES = ("video", "read", "features", "match", "map", "bridge", "remap", "exhaustive", "exhaustive map", "loops",
          "loop map", "undistort", "write")


def cpu_seconds() -> float:
    """CPU seconds (user + system) this process and its finished children (the COLMAP stages) used: on a
    shared machine the wall time also counts others' work, the CPU time does not."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def make_photos(src: Path, frames, folder: Path, size: tuple[int, int] | None) -> Path:
    """Frames ``frames`` of ``src`` in ``folder``: hard links, or JPEGs resized to ``size`` (W, H)."""
    folder.mkdir(parents=True)
    for i in frames:
        name = f"{i:04d}.jpg"
        if size is None:
            os.link(src / name, folder / name)
        else:
            with Image.open(src / name) as im:
                im.resize(size, Image.LANCZOS).save(folder / name, quality=92)
    return folder


def pose_case(name: str, photos: Path, reference: dict | None, opts: PosesOptions) -> tuple[str, dict | None]:
    """One case's line, and its poses (name -> Camera) when it placed any."""
    with tempfile.TemporaryDirectory() as tmp:
        t, cpu = time.perf_counter(), cpu_seconds()
        try:
            r = run_poses(photos, Path(tmp) / "scene", opts)
        except Exception as exc:  # a case that stops (too few placed) is a result too
            return f"{name:11s} failed after {time.perf_counter() - t:.0f} s: {exc}", None
        total, cpu = time.perf_counter() - t, cpu_seconds() - cpu
        names, cams, _ = read_sparse_model(Path(tmp) / "scene" / "sparse" / "0")
    print(format_summary(r), file=sys.stderr)
    poses = dict(zip(names, cams))
    vs = "-"
    if reference is not None:
        rot, _, _ = align_and_score(poses, reference)
        vs = f"{rot.max():.2f} deg (median {np.median(rot):.2f})"
    folded = "yes" if (r.folds() if r.is_sequence else []) else "no"
    st = dict(r.stage_seconds)
    return (f"{name:11s} placed {len(r.names):2d}/{r.found}  fold warning {folded:3s}  max rotation vs full walk "
            f"{vs:24s} " + " ".join(f"{s} {st[s]:.0f}" for s in STAGES if s in st) + f"  total {total:.0f} s, CPU {cpu:.0f} s"), poses


def run_cases(args) -> list[str]:
    size = tuple(int(v) for v in args.size.split("x")) if args.size else None
    lines, reference = [], None
    cases = ["full"] + [c for c in args.cases if c != "full"] if "full" in args.cases else args.cases
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            frames, case_size = CASES[case]
            photos = make_photos(Path(args.photos), frames, Path(tmp) / case, size or case_size)
            line, poses = pose_case(case, photos, reference, PosesOptions(force=True))
            if case == "full":
                reference = poses
            lines.append(line)
            print(line, flush=True)
    return lines


def run_configs(args) -> list[str]:
    lines, reference = [], None
    for cfg in args.configs:
        size, feats, matcher = cfg.split(":")
        opts = PosesOptions(matcher=matcher, max_size=int(size), max_features=int(feats), force=True)
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            try:
                r = run_poses(args.photos, Path(tmp) / "scene", opts)
            except Exception as exc:  # a config that fails to register enough photos is a result too
                lines.append(f"{cfg}: failed: {exc}")
                print(lines[-1], file=sys.stderr)
                continue
            total = time.perf_counter() - t
            names, cams, _ = read_sparse_model(Path(tmp) / "scene" / "sparse" / "0")
        poses = dict(zip(names, cams))
        reference = poses if reference is None else reference
        rot, centre, spread = align_and_score(poses, reference)
        st = dict(r.stage_seconds)
        lines.append(f"{cfg:24s} registered {len(r.names):3d}/{r.found}  max turn {r.jumps_deg.max():6.1f} deg  "
                     f"folds {len(r.folds())}  vs first: {np.median(rot):.2f} deg {100 * np.median(centre) / spread:.2f}%  "
                     + "  ".join(f"{s} {st.get(s, 0):5.1f}" for s in ("features", "match", "map", "undistort", "write"))
                     + f"  total {total:5.1f} s")
        print(lines[-1], flush=True)
    return lines


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--photos", default=str(BEER))
    p.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    p.add_argument("--size", metavar="WxH", help="scale every case's photos to this size (default: as they are)")
    p.add_argument("--configs", nargs="+", help="sweep MAX_SIZE:MAX_FEATURES:MATCHER on the full walk instead")
    args = p.parse_args(argv)
    started = datetime.datetime.now().isoformat(timespec="minutes")
    lines = run_configs(args) if args.configs else run_cases(args)
    print(f"\nsummary (started {started}, {os.cpu_count()} cores)")
    for line in lines:
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
