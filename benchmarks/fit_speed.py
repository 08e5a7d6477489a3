"""Fit a synth scene (default `table`) at 200x200 (100 training + 25 held-out views); print speed and quality.

Prints the cores' sgemm rate (numpy 262144x64 @ 64x64: the machine's speed today, to set the figures
beside), held-out PSNR every --eval-every steps and after each epoch with the training time (evaluations
not counted), the time to first reach 25, 28, 30
and 32 dB, the PSNR at the end of the schedule against the targets (30 dB within 300 s, >= 32 dB at the
end, <= 15 min of training), training rays and samples per second, and peak memory. Usage:

    .venv/bin/python benchmarks/fit_speed.py [--epochs N] [--grid-res N] [--data out/bench/table200] [--preset default]
        [--fit-args "--entropy 0.01"]

With no --epochs and no --grid-res the fit runs its default schedule (epochs sized to the dataset: 2 here;
the grid from the pixel footprint: 147 here).
"""

from __future__ import annotations

import argparse
import resource
import shlex
import shutil
import sys
import time
from pathlib import Path

from radiance.cli import main as radiance
from radiance.cores import sgemm_gflops


def parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default="out/bench/table200", help="dataset folder (rendered if missing)")
    p.add_argument("--run", default="out/bench/fit_speed", help="run folder (replaced)")
    p.add_argument("--scene", default="table")
    p.add_argument("--epochs", type=int, default=0, help="epochs (default 0: the fit's own, sized to the dataset)")
    p.add_argument("--preset", default="default", choices=["default", "tiny"])
    p.add_argument("--eval-every", type=int, default=150,
                   help="steps between held-out evaluations inside an epoch, for the times to 25-32 dB (0: at "
                        "epoch ends only; evaluations are not counted as training time)")
    p.add_argument("--grid-res", type=int, default=0,
                   help="final grid (default 0: the fit's own choice, one voxel per pixel footprint, 147 here; "
                        "the README's earlier figures used 160)")
    p.add_argument("--fit-args", default="", help="more `radiance fit` options, for an A/B run (e.g. \"--entropy 0.01\")")
    return p.parse_args()


def main() -> int:
    args = parse()
    print(f"cores today: numpy sgemm 262144x64 @ 64x64 at {sgemm_gflops():.0f} GFLOP/s (radiance.cores, the figure "
          "the fit's plan scales its rates by)")
    data, run = Path(args.data), Path(args.run)
    if not (data / "manifest.json").is_file():
        t0 = time.perf_counter()
        if radiance(["synth", args.scene, str(data), "--views", "100", "--test-views", "25", "--res", "200"]):
            return 1
        print(f"synth: {time.perf_counter() - t0:.1f} s for 125 views at 200x200")
    shutil.rmtree(run, ignore_errors=True)
    t0 = time.perf_counter()
    grid = ["--grid-res", str(args.grid_res)] if args.grid_res > 0 and args.preset == "default" else []
    epochs = ["--epochs", str(args.epochs)] if args.epochs > 0 else []
    evals = ["--eval-every", str(args.eval_every)] if args.eval_every > 0 else []
    if radiance(["fit", str(data), "--out", str(run), "--preset", args.preset, "--no-progress", *evals, *epochs, *grid,
                 *shlex.split(args.fit_args)]):
        return 1
    wall = time.perf_counter() - t0
    from radiance.train.records import read_metrics

    records = read_metrics(run)
    print("\nepoch  psnr(dB)  ssim    train_s  rays/s    samples/s  grid")  # fractions: evaluations within an epoch
    for r in records:
        at = r.epoch - 1 + r.epoch_fraction
        print(f"{at:5.2f}  {r.psnr:8.2f}  {r.ssim:.4f}  {r.elapsed_s:7.1f}  {r.rays_per_s:8.0f}  "
              f"{r.samples_per_s:9.0f}  {r.grid_res}")
    for target in (25, 28, 30, 32):
        hit = next((r for r in records if r.psnr >= target), None)
        print(f"time to {target} dB: " + (f"{hit.elapsed_s:.1f} s (epoch {hit.epoch - 1 + hit.epoch_fraction:.2f})"
                                          if hit else "not reached"))
    last = records[-1]
    hit30 = next((r.elapsed_s for r in records if r.psnr >= 30), None)
    print(f"end of schedule: {last.psnr:.2f} dB after {last.elapsed_s:.1f} s of training; targets: 30 dB within "
          f"300 s {'met' if hit30 is not None and hit30 <= 300 else 'not met'}, >= 32 dB at the end "
          f"{'met' if last.psnr >= 32 else 'not met'}, schedule <= 900 s {'met' if last.elapsed_s <= 900 else 'not met'}")
    peak_gib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    print(f"wall time with the evaluations: {wall:.1f} s; peak memory {peak_gib:.2f} GiB")
    sgemm_gflops.cache_clear()
    print(f"cores after: numpy sgemm at {sgemm_gflops():.0f} GFLOP/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
