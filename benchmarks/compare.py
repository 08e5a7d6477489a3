"""Voxel grid against the MLP NeRF on scene (1) `table` at 100x100, each with the same training-time budget.

Renders the dataset if missing (100 training views, --test-views held out), runs ``radiance compare``
with --budget MINUTES per model (the grid as the demo fits 100-pixel data: 96^3, 4096-ray batches,
evaluated every --grid-eval-every steps so its PSNR curve is fine-grained; NeRF at the paper's settings,
evaluated at the end of its budget), then prints each model's held-out PSNR at the end of its budget,
its training rays/s, and how long the grid took to first reach the NeRF's final PSNR (with the ratio of
the budget to that time). Usage:

    .venv/bin/python benchmarks/compare.py [--budget 10] [--data out/bench/compare_table100] [--out out/bench/compare]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from radiance.cli import main as radiance


def parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--budget", type=float, default=10.0, help="training minutes per model (default 10)")
    p.add_argument("--data", default="out/bench/compare_table100", help="dataset folder (rendered if missing)")
    p.add_argument("--out", default="out/bench/compare", help="comparison folder (replaced)")
    p.add_argument("--test-views", type=int, default=4, help="held-out views when rendering the dataset")
    p.add_argument("--epochs", default="1,2,5,10", help="epochs to report; also each model's epoch plan")
    p.add_argument("--grid-eval-every", type=int, default=5, help="grid: steps between evaluations")
    return p.parse_args()


def first_reach(curve: list[list[float]], target: float) -> float | None:
    """Training time (s) of the first evaluation with PSNR >= target, None when never."""
    return next((t for t, p in curve if p >= target), None)


def main() -> int:
    args = parse()
    data, out = Path(args.data), Path(args.out)
    if not (data / "manifest.json").is_file():
        t0 = time.perf_counter()
        if radiance(["synth", "table", str(data), "--views", "100", "--test-views", str(args.test_views),
                     "--res", "100"]):
            return 1
        print(f"synth: {time.perf_counter() - t0:.1f} s")
    shutil.rmtree(out, ignore_errors=True)
    from radiance import backend

    backend.use_variant("cpu")
    from radiance.compare import compare, parse_epochs
    from radiance.config import RunConfig

    configs = {m: RunConfig.default(m) for m in ("grid", "nerf")}
    for cfg in configs.values():
        cfg.fit.budget_minutes = args.budget
    grid = configs["grid"]
    grid.field.grid_res, grid.fit.batch_rays, grid.fit.eval_every = 96, 4096, args.grid_eval_every
    compare(data, configs, out, parse_epochs(args.epochs), progress=False)
    summary = json.loads((out / "summary.json").read_text())
    grid, nerf = summary["runs"]["grid"], summary["runs"]["nerf"]
    print(f"\n{summary['comparison']}: {summary['reason']}")
    for name, r in (("grid", grid), ("nerf", nerf)):
        f = r["final"]
        print(f"{name:5s} held-out PSNR {f['psnr']:6.2f} dB  SSIM {f['ssim']:.4f} after {f['train_s']:7.1f} s of "
              f"training ({r['epochs_trained']:.3g} epochs, {r['rays_per_s']:.0f} rays/s, "
              f"{r['samples_per_s']:.3g} samples/s, peak {r['peak_memory_gib']:.2f} GiB)")
    target = nerf["final"]["psnr"]
    hit = first_reach(grid["curve"], target)
    if hit is None:
        print(f"the grid never reached the NeRF's {target:.2f} dB within its budget")
    else:
        ratio = nerf["final"]["train_s"] / max(hit, 1e-9)
        bound = " (at its first evaluation: an upper bound)" if hit == grid["curve"][0][0] else ""
        print(f"the grid first reached the NeRF's final {target:.2f} dB after {hit:.1f} s of training{bound}: "
              f"{ratio:.0f}x less than the NeRF's {nerf['final']['train_s']:.0f} s")
    print(f"summary: {out / 'summary.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
