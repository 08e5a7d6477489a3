"""Time of ``radiance synth`` (100 views at 200x200 by default) per scene, and its seed-to-seed PSNR.

CPU seconds (all threads) are printed beside wall seconds: on a shared machine, CPU / cores is the wall
time an idle machine would take.

Seed-to-seed PSNR: the same views rendered with two sampler seeds, compared on the 8-bit sRGB values
the datasets store; it bounds the PSNR any fitted field can be scored at. From the repository root:
    nice -n 10 .venv/bin/python -m benchmarks.synth_speed [--scenes table glossy thin] [--views 100] [--res 200]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from radiance import backend


def seed_to_seed_psnr(name: str, n_views: int, res: int, spp: int | None) -> list[float]:
    """PSNR (dB) between two seeds' renders of ``n_views`` hemisphere views of scene ``name``."""
    import mitsuba as mi

    from radiance import synth
    from scenes import SCENES

    spec = SCENES[name]
    views = list(synth.make_views(spec, "hemisphere", n_views, 0, res, seed=0).values())
    scene = synth.load_scene(spec, views[0][0], spec.spp if spp is None else spp)
    params = mi.traverse(scene)
    out = []
    for cam, sd in views:
        a, b = (synth.srgb8(synth.render_view(scene, params, cam, s)).astype(np.float64) for s in (sd, sd + 1))
        out.append(10 * np.log10(255.0**2 / max(np.mean((a - b) ** 2), 1e-12)))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", nargs="*", default=None)
    p.add_argument("--views", type=int, default=100)
    p.add_argument("--res", type=int, default=200)
    p.add_argument("--spp", type=int, default=None)
    p.add_argument("--psnr-views", type=int, default=5)
    args = p.parse_args()
    backend.use_variant("cpu")
    from radiance import synth
    from scenes import SCENES

    for name in args.scenes or list(SCENES):
        psnr = seed_to_seed_psnr(name, args.psnr_views, args.res, args.spp)
        with tempfile.TemporaryDirectory() as tmp:
            t0, c0 = time.perf_counter(), time.process_time()
            synth.synthesize(name, f"{tmp}/ds", views=args.views, test_views=0, res=args.res, spp=args.spp)
            seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
        spp = SCENES[name].spp if args.spp is None else args.spp
        print(f"{name:8s} spp {spp:4d}  {args.views} views {args.res}x{args.res}: {seconds:6.1f} s wall, "
              f"{cpu:6.1f} s CPU  seed-to-seed PSNR mean {np.mean(psnr):.2f} dB, min {np.min(psnr):.2f} dB", flush=True)


if __name__ == "__main__":
    main()
