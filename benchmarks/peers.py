"""radiance's grid, Mitsuba's own radiance-field reconstruction and the MLP NeRF on one dataset, in one run.

Each system trains in its own process, one after another (never side by side), on a NeRF-synthetic
folder (transforms_train.json / transforms_test.json, as `radiance synth` writes; rendered when missing:
the table at 200x200, 100 training and 5 held-out views: the MLP NeRF renders about 200 rays/s here, so
its evaluation of 5 views takes a quarter of an hour, of 25 over an hour), with a training-time budget for
the grid and the NeRF; Mitsuba's reconstruction runs its whole schedule unless --mitsuba-minutes cuts it.
Held-out PSNR is measured along the way (evaluation time not counted). Mitsuba's reconstruction is the
mitsuba-tutorials notebook inverse_rendering/radiance_field_reconstruction.ipynb ported to such folders:
pass the port's path with --mitsuba (it writes OUT/metrics.json with stage, pass, res, iters, elapsed_s,
psnr). Prints each system's PSNR against training time, its rays and samples per second (Mitsuba's samples
are its loop's steps: each ray's chord through its box over the step, from the training cameras), the time
each needs to reach the others' final PSNR, and the ratios.

    .venv/bin/python benchmarks/peers.py [out/bench/peers_table200] --mitsuba PATH/mitsuba_relufield.py \\
        [--minutes 5] [--mitsuba-minutes 0] [--nerf-minutes 10] [--out out/bench/peers]
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

MITSUBA_BOX = 1.5  # the port's grid box [-B, B]^3 (its --box default)
MITSUBA_BATCH = 256 * 256  # rays per iteration (its --batch default)


def parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", nargs="?", default="out/bench/peers_table200",
                   help="NeRF-synthetic dataset folder (rendered when missing: the table, 200x200, 100 + 5 views)")
    p.add_argument("--mitsuba", required=True, help="path of the Mitsuba tutorial's port (mitsuba_relufield.py)")
    p.add_argument("--minutes", type=float, default=5.0, help="training budget of the grid")
    p.add_argument("--mitsuba-minutes", type=float, default=0.0,
                   help="training budget of Mitsuba's reconstruction (default 0: its whole schedule)")
    p.add_argument("--nerf-minutes", type=float, default=10.0, help="training budget of the MLP NeRF")
    p.add_argument("--out", default="out/bench/peers", help="folder of the three runs (replaced)")
    p.add_argument("--eval-every", type=int, default=25,
                   help="grid: steps between held-out evaluations (default 25: fine enough to time early crossings)")
    p.add_argument("--passes", type=int, default=3, help="Mitsuba: passes over the rays per resolution stage "
                                                         "(3: the schedule the issue measured, 4 stages x 3)")
    p.add_argument("--keep", action="store_true", help="keep the runs OUT already holds (each system's "
                                                       "metrics.json) and run only the missing ones")
    return p.parse_args()


def run(cmd: list[str], label: str, **options) -> float:
    """Run a child to its end (``options``: subprocess.run's, such as cwd and env); its wall time (s).
    Exits when it fails."""
    print(f"\n== {label}: {' '.join(cmd)}", flush=True)
    t0 = time.perf_counter()
    if subprocess.run(cmd, **options).returncode:
        sys.exit(f"{label} failed")
    return time.perf_counter() - t0


def radiance_curve(run_dir: Path) -> tuple[list[tuple[float, float]], float, float]:
    """(elapsed_s, psnr) records of a radiance run, its training rays/s and density samples/s (means
    weighted by time)."""
    records = json.loads((run_dir / "metrics.json").read_text())
    records = records["records"] if isinstance(records, dict) else records
    curve = [(r["elapsed_s"], r["psnr"]) for r in records]
    last = records[-1]
    return curve, last["rays_per_s"], last["samples_per_s"]


def chord_steps(data: Path, res: int) -> float:
    """Mean number of the Mitsuba loop's steps per training ray at grid ``res``: each ray's chord through
    [-B, B]^3 over the step 2B / res (pixels of every 8th training view, every 4th row and column)."""
    meta = json.loads((data / "transforms_train.json").read_text())
    frames = meta["frames"][::8]
    first = data / (frames[0]["file_path"] + ("" if frames[0]["file_path"].endswith(".png") else ".png"))
    from PIL import Image

    width, height = Image.open(first).size
    focal = 0.5 * width / math.tan(0.5 * meta["camera_angle_x"])
    v, u = np.mgrid[0:height:4, 0:width:4] + 0.5
    cam = np.stack([(u - 0.5 * width) / focal, -(v - 0.5 * height) / focal, -np.ones_like(u)], -1).reshape(-1, 3)
    steps = []
    for f in frames:
        c2w = np.asarray(f["transform_matrix"], dtype=np.float64)
        d = cam @ c2w[:3, :3].T
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        o = c2w[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            t0, t1 = (-MITSUBA_BOX - o) / d, (MITSUBA_BOX - o) / d
        near = np.maximum(np.nanmax(np.minimum(t0, t1), axis=1), 0.0)
        far = np.nanmin(np.maximum(t0, t1), axis=1)
        steps.append(np.maximum(far - near, 0.0) / (2 * MITSUBA_BOX / res))
    return float(np.mean(np.concatenate(steps)))


def mitsuba_curve(out: Path, data: Path) -> tuple[list[tuple[float, float]], list[str]]:
    """(elapsed_s, psnr) records of the Mitsuba run and a line per resolution with its rays and loop steps
    per second."""
    records = json.loads((out / "metrics.json").read_text())
    curve = [(r["elapsed_s"], r["psnr"]) for r in records]
    lines, prev_t, prev_it = [], 0.0, 0
    for res in sorted({r["res"] for r in records}):
        stage = [r for r in records if r["res"] == res]
        seconds, iters = stage[-1]["elapsed_s"] - prev_t, stage[-1]["iters"] - prev_it
        prev_t, prev_it = stage[-1]["elapsed_s"], stage[-1]["iters"]
        if seconds > 0:
            rays = iters * MITSUBA_BATCH / seconds
            lines.append(f"  mitsuba at {res:3d}^3: {rays / 1e3:7.1f}k rays/s, {chord_steps(data, res):5.1f} loop steps "
                         f"per ray, {rays * chord_steps(data, res) / 1e6:5.2f} M samples/s")
    return curve, lines


def first_reach(curve: list[tuple[float, float]], target: float) -> float | None:
    """Training time (s) of the first record at or above ``target`` dB, None when never."""
    return next((t for t, p in curve if p >= target), None)


def main() -> int:
    args = parse()
    data, out = Path(args.data), Path(args.out)
    if not (data / "transforms_train.json").is_file():
        run([sys.executable, "-m", "radiance.cli", "synth", "table", str(data), "--views", "100", "--test-views", "5",
             "--res", "200"], "dataset")
    out.mkdir(parents=True, exist_ok=True)
    py = sys.executable
    fit = [py, "-m", "radiance.cli", "fit", str(data), "--no-progress"]
    runs = {"grid": ([*fit, "--out", str(out / "grid"), "--budget", str(args.minutes), "--eval-every",
                      str(args.eval_every)], "radiance grid"),
            "mitsuba": ([py, args.mitsuba, str(data), str(out / "mitsuba"), "--downscale", "1", "--passes",
                         str(args.passes), "--budget", str(args.mitsuba_minutes)], "Mitsuba's reconstruction"),
            "nerf": ([*fit, "--out", str(out / "nerf"), "--model", "nerf", "--budget", str(args.nerf_minutes)],
                     "MLP NeRF")}
    for name, (cmd, label) in runs.items():
        if args.keep and (out / name / "metrics.json").is_file():
            print(f"== {label}: kept {out / name}")
            continue
        shutil.rmtree(out / name, ignore_errors=True)
        run(cmd, label)

    grid, grid_rays, grid_samples = radiance_curve(out / "grid")
    nerf, nerf_rays, _ = radiance_curve(out / "nerf")
    mitsuba, mitsuba_lines = mitsuba_curve(out / "mitsuba", data)
    curves = {"grid": grid, "mitsuba": mitsuba, "nerf": nerf}
    print("\nheld-out PSNR against training time")
    for name, curve in curves.items():
        print(f"  {name:8s} " + "  ".join(f"{t:6.1f}s {p:5.2f}" for t, p in curve))
    print(f"  grid: {grid_rays / 1e3:.1f}k rays/s, {grid_samples / 1e6:.2f} M density samples/s (last record); "
          f"nerf: {nerf_rays / 1e3:.2f}k rays/s")
    print("\n".join(mitsuba_lines))
    print("\ntime to reach another system's final PSNR")
    for name, curve in curves.items():
        for other, theirs in curves.items():
            if other == name:
                continue
            target, their_time = theirs[-1][1], theirs[-1][0]
            hit = first_reach(curve, target)
            ratio = f" ({their_time / hit:.1f}x sooner than {other}'s {their_time:.0f} s)" if hit else ""
            print(f"  {name:8s} to {other}'s {target:.2f} dB: " + (f"{hit:.1f} s{ratio}" if hit else "not reached"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
