"""Real-capture paths on the `room` scene (the table's objects inside walls): what each buys, same data.

Three comparisons, each fitted one after the other with the same settings (grid 96, --batch-rays B,
--epochs E) and scored on the same held-out views:
- 360-degree rig (hemisphere): the plain bounded grid (--outer-res 0) against the background grid over
  contracted space (--outer-res 64, the default for photos, with its default distortion and box-entropy
  terms, 0.01 each);
- forward-facing rig (LLFF-like): the NDC grid (--ndc on, chosen by itself for such a rig) against the
  360-degree path on the same data (--ndc off: the world box + background grid);
- an arc in front of a wall (the arc rig: 90 degrees of azimuth, every camera facing the +y wall) against
  a full orbit of the same room (the orbit rig), both with the fit's defaults (the background grid).
Renders the datasets if missing and prints held-out PSNR / SSIM after each epoch with the training time,
and for the world-box runs the floaters (the mean opacity that the box alone, its background grid
switched off, gives held-out pixels whose true surface lies beyond the box: 0 = a clean box) and whether
the walls and floor came out as surfaces (the median relative error of the rendered depth there), and the
PSNR of the object's pixels and of the room's apart.
The defaults give 1560 steps at 40 views (8 x 195): 3 epochs of 4096-ray batches (300 steps) left both 360-degree runs
underfitted (17.0-17.2 dB, 18 dB on the training rays) and hid the background grid's gain.
Usage:

    .venv/bin/python benchmarks/backgrounds.py [--epochs 8] [--res 100] [--views 40] [--batch-rays 2048]
                                               [--rigs hemisphere forward arc] [--out out/bench/backgrounds]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from radiance.cli import main as radiance

# (comparison, rig, path, flags): each comparison's two cases, the first the reference
CASES = (("hemisphere", "hemisphere", "bounded", ["--outer-res", "0"]),
         ("hemisphere", "hemisphere", "background grid", ["--outer-res", "64"]),
         ("forward", "forward", "ndc", ["--ndc", "on"]),
         ("forward", "forward", "360 path", ["--ndc", "off", "--outer-res", "64"]),
         ("arc", "orbit", "defaults", []),
         ("arc", "arc", "defaults", []))


def parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--epochs", type=int, default=8)
    p.add_argument("--res", type=int, default=100, help="image width and height (default 100)")
    p.add_argument("--views", type=int, default=40, help="training views (default 40; views // 4 held out)")
    p.add_argument("--batch-rays", type=int, default=2048, help="rays per step (default 2048)")
    p.add_argument("--rigs", nargs="+", choices=("hemisphere", "forward", "arc"),
                   default=["hemisphere", "forward", "arc"], help="which comparisons to run (default all three; "
                   "arc: the arc against an orbit)")
    p.add_argument("--out", default="out/bench/backgrounds", help="datasets and runs (runs replaced)")
    return p.parse_args()


def beyond_the_box(run: Path) -> dict[str, np.ndarray]:
    """Over the held-out pixels, split by whether their true surface (the dataset's depth/<name>.exr) lies
    in the box or beyond its far side ('room': also the rays that miss the box): 'floaters', the box-only
    opacity of the room pixels whose rays cross the box; 'depth_error', the relative error of the full
    field's z-depth on the room pixels (1 where it renders less than half opaque); 'object_se', 'room_se',
    the squared colour errors (mean over channels) of either set."""
    import OpenEXR

    from radiance import backend
    backend.use_variant("cpu")
    from radiance.train.checkpoint_files import latest_epoch
    from radiance.train.run import load_run, restore_run
    from radiance.render.image import camera_rays, render_image

    cfg, ds = load_run(run)
    field, _, background = restore_run(run, cfg, ds, latest_epoch(run))
    lo, hi, has_outer = field.box_min, field.box_max, field.outer
    parts = {"floaters": [], "depth_error": [], "object_se": [], "room_se": []}
    for i in ds.test:
        cam = ds.cameras[i]
        field.outer = has_outer
        rgb, z, _ = render_image(field, cam, background, cfg.render.chunk_rays)
        field.outer = False  # the box alone: march() instead of march_unbounded()
        opacity = render_image(field, cam, background, cfg.render.chunk_rays)[2].reshape(-1)
        with OpenEXR.File(str(Path(cfg.data) / "depth" / f"{Path(ds.names[i]).stem}.exr")) as f:
            z_true = np.asarray(f.channels()["Y"].pixels).reshape(-1)
        o, d = (a.astype(np.float64) for a in camera_rays(cam))
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.stack([(lo - o) / d, (hi - o) / d])
        t_in, t_out = np.nanmax(np.min(t, 0), 1), np.nanmin(np.max(t, 0), 1)
        t_true = z_true / (d @ cam.world_from_cam[:3, 2])  # z-depth -> distance along the unit ray
        crosses = t_in < t_out
        in_box = crosses & (t_true <= t_out * 1.01) & (z_true > 0)
        parts["floaters"].append(opacity[crosses & (t_true > t_out * 1.01)])
        z, room = z.reshape(-1), ~in_box & (z_true > 0)
        parts["depth_error"].append(np.where(z[room] > 0, np.abs(z[room] - z_true[room]) / z_true[room], 1.0))
        se = np.mean((rgb.reshape(-1, 3) - ds.images[i].reshape(-1, 3)) ** 2, axis=1)
        parts["object_se"].append(se[in_box])
        parts["room_se"].append(se[~in_box])
    return {k: np.concatenate(v) for k, v in parts.items()}


def psnr_of(squared_errors: np.ndarray) -> float:
    """PSNR (dB, peak 1) of pixels' squared colour errors."""
    return float(-10 * np.log10(np.mean(squared_errors)))


def main() -> int:
    args = parse()
    out = Path(args.out)
    rows = []
    for comparison, rig, name, flags in (case for case in CASES if case[0] in args.rigs):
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
        world = flags[:2] != ["--ndc", "on"]  # a world box (an NDC box has no "beyond")
        rows.append((comparison, rig, name, " ".join(flags), metrics, beyond_the_box(run) if world else None))
    print(f"\nroom, {args.res}x{args.res}, {args.views} training views, grid 96, {args.batch_rays}-ray batches")
    print(f"{'rig':11s} {'path':16s} {'flags':26s} " + " ".join(f"{'epoch ' + str(e):>14s}" for e in
                                                              range(1, args.epochs + 1)))
    for _, rig, name, flags, metrics, beyond in rows:
        cells = " ".join(f"{m['psnr']:6.2f} dB {m['elapsed_s']:4.0f}s" for m in metrics)
        extra = ""
        if beyond is not None:
            floaters, depth_error = beyond["floaters"], beyond["depth_error"]
            extra = (f"  box opacity over the background: mean {floaters.mean():.3f}, median "
                     f"{np.median(floaters):.3f}, > 0.5 on {np.mean(floaters > 0.5):.1%}; depth error beyond the "
                     f"box: median {np.median(depth_error):.1%}, within 5% on {np.mean(depth_error < 0.05):.1%}; "
                     f"PSNR of the object's pixels {psnr_of(beyond['object_se']):.2f} dB, of the room's "
                     f"{psnr_of(beyond['room_se']):.2f} dB")
        print(f"{rig:11s} {name:16s} {flags:26s} {cells}{extra}")
    for comparison in args.rigs:
        a, b = [r for r in rows if r[0] == comparison]
        label = lambda row: f"{row[1]} {row[2]}"  # noqa: E731
        print(f"{comparison}: {label(a)} {a[4][-1]['psnr']:.2f} dB, {label(b)} {b[4][-1]['psnr']:.2f} dB "
              f"({b[4][-1]['psnr'] - a[4][-1]['psnr']:+.2f} dB for {label(b)}), SSIM {a[4][-1]['ssim']:.4f} / "
              f"{b[4][-1]['ssim']:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
