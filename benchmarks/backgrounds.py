"""Real-capture paths on the `room` scene (the table's objects inside walls): what each buys, same data.

Two comparisons, each fitted one after the other with the same settings (grid 96, --batch-rays B,
--epochs E) and scored on the same held-out views:
- 360-degree rig (hemisphere): the plain bounded grid (--outer-res 0) against the background grid over
  contracted space (--outer-res 64, the default for photos, with its default distortion and box-entropy
  terms, 0.01 each);
- forward-facing rig (LLFF-like): the NDC grid (--ndc on, chosen by itself for such a rig) against the
  360-degree path on the same data (--ndc off: the world box + background grid).
Renders the datasets if missing and prints held-out PSNR / SSIM after each epoch with the training time,
and for the 360-degree runs the floaters: the mean opacity that the box alone (its background grid
switched off) gives held-out pixels whose true surface lies beyond the box (0 = a clean box).
The defaults give 1560 steps at 40 views (8 x 195): 3 epochs of 4096-ray batches (300 steps) left both 360-degree runs
underfitted (17.0-17.2 dB, 18 dB on the training rays) and hid the background grid's gain.
Usage:

    .venv/bin/python benchmarks/backgrounds.py [--epochs 8] [--res 100] [--views 40] [--batch-rays 2048]
                                               [--rigs hemisphere forward] [--out out/bench/backgrounds]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from radiance.cli import main as radiance

CASES = (("hemisphere", "bounded", ["--outer-res", "0"]), ("hemisphere", "background grid", ["--outer-res", "64"]),
         ("forward", "ndc", ["--ndc", "on"]), ("forward", "360 path", ["--ndc", "off", "--outer-res", "64"]))


def parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--epochs", type=int, default=8)
    p.add_argument("--res", type=int, default=100, help="image width and height (default 100)")
    p.add_argument("--views", type=int, default=40, help="training views (default 40; views // 4 held out)")
    p.add_argument("--batch-rays", type=int, default=2048, help="rays per step (default 2048)")
    p.add_argument("--rigs", nargs="+", choices=("hemisphere", "forward"), default=["hemisphere", "forward"],
                   help="which comparisons to run (default both)")
    p.add_argument("--out", default="out/bench/backgrounds", help="datasets and runs (runs replaced)")
    return p.parse_args()


def box_floaters(run: Path):
    """Box-only opacity (numpy array) of the held-out pixels whose rays cross the box and whose true surface
    (the dataset's depth/<name>.exr) lies beyond the box's far side."""
    import OpenEXR

    from radiance import backend
    backend.use_variant("cpu")
    from radiance.train.checkpoint import latest_epoch
    from radiance.train.run import load_run, restore_run
    from radiance.render.image import camera_rays, render_image

    cfg, ds = load_run(run)
    field, _, background = restore_run(run, cfg, ds, latest_epoch(run))
    field.outer = False  # the box alone: march() instead of march_unbounded()
    lo, hi = field.box_min, field.box_max
    covered = []
    for i in ds.test:
        cam = ds.cameras[i]
        opacity = render_image(field, cam, background, cfg.render.chunk_rays)[2].reshape(-1)
        with OpenEXR.File(str(Path(cfg.data) / "depth" / f"{Path(ds.names[i]).stem}.exr")) as f:
            z_true = np.asarray(f.channels()["Y"].pixels).reshape(-1)
        o, d = (a.astype(np.float64) for a in camera_rays(cam))
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.stack([(lo - o) / d, (hi - o) / d])
        t_in, t_out = np.nanmax(np.min(t, 0), 1), np.nanmin(np.max(t, 0), 1)
        t_true = z_true / (d @ cam.world_from_cam[:3, 2])  # z-depth -> distance along the unit ray
        beyond = (t_in < t_out) & (t_true > t_out * 1.01)
        covered.append(opacity[beyond])
    return np.concatenate(covered)


def main() -> int:
    args = parse()
    out = Path(args.out)
    rows = []
    for rig, name, flags in (case for case in CASES if case[0] in args.rigs):
        data = out / f"room_{rig}_{args.res}"
        if not (data / "manifest.json").is_file():
            if radiance(["synth", "room", str(data), "--views", str(args.views), "--res", str(args.res),
                         "--rig", rig]):
                return 1
        run = out / "runs" / f"{rig}_{name.replace(' ', '_')}"
        shutil.rmtree(run, ignore_errors=True)
        if radiance(["fit", str(data), "--out", str(run), "--epochs", str(args.epochs), "--grid-res", "96",
                     "--batch-rays", str(args.batch_rays), "--no-progress", *flags]):
            return 1
        metrics = json.loads((run / "metrics.json").read_text())
        rows.append((rig, name, " ".join(flags), metrics, box_floaters(run) if rig == "hemisphere" else None))
    print(f"\nroom, {args.res}x{args.res}, {args.views} training views, grid 96, {args.batch_rays}-ray batches")
    print(f"{'rig':11s} {'path':16s} {'flags':26s} " + " ".join(f"{'epoch ' + str(e):>14s}" for e in
                                                              range(1, args.epochs + 1)))
    for rig, name, flags, metrics, floaters in rows:
        cells = " ".join(f"{m['psnr']:6.2f} dB {m['elapsed_s']:4.0f}s" for m in metrics)
        extra = "" if floaters is None else (f"  box opacity over the background: mean {floaters.mean():.3f}, "
                                             f"median {np.median(floaters):.3f}, > 0.5 on {np.mean(floaters > 0.5):.1%}")
        print(f"{rig:11s} {name:16s} {flags:26s} {cells}{extra}")
    for rig in args.rigs:
        a, b = [r for r in rows if r[0] == rig]
        print(f"{rig}: {a[1]} {a[3][-1]['psnr']:.2f} dB, {b[1]} {b[3][-1]['psnr']:.2f} dB "
              f"({b[3][-1]['psnr'] - a[3][-1]['psnr']:+.2f} dB for {b[1]}), SSIM {a[3][-1]['ssim']:.4f} / "
              f"{b[3][-1]['ssim']:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
