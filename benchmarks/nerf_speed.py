"""Training speed of the Dr.Jit MLP NeRF at the paper's settings (8 x 256, 64 + 128 samples, 1024-ray steps).

Times --steps training steps (after --warmup) of ``radiance.train.fit.train_step`` on a dataset (default: the
`table` scene at 100x100 that benchmarks/compare.py renders) and prints seconds per step, training rays/s,
network samples/s and "full rays"/s (samples / (64 + 64 + 128): rays that each get every sample, as in a
PyTorch NeRF; rays that miss the scene's box get no samples here), plus a 256x256x4096 sgemm's rate
measured before and after, to show how busy the machine was. benchmarks/nerf_torch_reference.py times a
PyTorch NeRF doing the same work on the same machine; run both back to back. Usage:

    .venv/bin/python benchmarks/nerf_speed.py [--data out/bench/compare_table100] [--steps 5] [--warmup 2]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def gemm_rate() -> float:
    """GFLOP/s of numpy's float32 (256, 256) @ (256, 4096), the NeRF trunk's block product."""
    a, b = np.random.rand(256, 256).astype(np.float32), np.random.rand(256, 4096).astype(np.float32)
    a @ b
    t0 = time.perf_counter()
    for _ in range(20):
        a @ b
    return 2 * 256 * 256 * 4096 * 20 / (time.perf_counter() - t0) / 1e9


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default="out/bench/compare_table100")
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--batch-rays", type=int, default=1024)
    args = p.parse_args()
    from radiance import backend

    backend.use_variant("cpu")
    import drjit as dr
    import mitsuba as mi

    from radiance.cores import sgemm_gflops

    from radiance.config import RunConfig
    from radiance.data import load_dataset
    from radiance.train.fit import train_step
    from radiance.train.optim import make_optimizer, set_learning_rates
    from radiance.train.rays import training_rays
    from radiance.train.registry import build_model
    from radiance.train.scene import resolve_background, scene_of

    cfg = RunConfig.default("nerf")
    cfg.fit.batch_rays = args.batch_rays
    ds = load_dataset(args.data)
    model = build_model(cfg, scene_of(ds))
    field = model.field
    background = resolve_background(cfg, ds)
    opt = make_optimizer(model, field.initial_params(), background)
    rays = training_rays(ds)
    perm = mi.UInt32(np.random.default_rng(0).permutation(rays.count).astype(np.uint32))
    n = args.batch_rays
    times, samples = [], 0
    for i in range(args.warmup + args.steps):
        if i == args.warmup:
            print(f"sgemm 256x256x4096 before timing: {gemm_rate():.0f} GFLOP/s; the cores' sgemm "
                  f"(radiance.cores) {sgemm_gflops():.0f} GFLOP/s")
        t0 = time.perf_counter()
        set_learning_rates(opt, model, i / 1000)
        loss, out = train_step(model, opt, rays, perm, n * i, n, i, background)
        float(loss[0])
        dr.sync_thread()
        if i >= args.warmup:
            times.append(time.perf_counter() - t0)
            samples += out.n_density
        print(f"step {i}: {time.perf_counter() - t0:.2f} s, {out.n_density} network samples, loss {float(loss[0]):.4f}")
    per_step = float(np.mean(times))
    per_sample = 2 * cfg.nerf.coarse_samples + cfg.nerf.fine_samples
    flops = 3 * field.coarse.flops_per_sample * samples  # forward + backward (2x) per network sample
    print(f"{per_step:.2f} s per {n}-ray step (mean of {len(times)}): {n / per_step:.0f} training rays/s, "
          f"{samples / sum(times):.3g} network samples/s = {samples / sum(times) / per_sample:.0f} full rays/s "
          f"({per_sample} samples each), {flops / sum(times) / 1e9:.0f} GFLOP/s in the networks")
    print(f"sgemm 256x256x4096 after timing: {gemm_rate():.0f} GFLOP/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
