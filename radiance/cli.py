"""The ``radiance`` command: arguments -> settings -> stage calls. Bad input ends in one line, exit 2."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

from radiance.errors import InputError


def _add_info(sub):
    p = sub.add_parser("info", help="describe the backend, or a dataset folder")
    p.add_argument("data", nargs="?", help="dataset folder to describe (LLFF, transforms.json, COLMAP, synth)")
    p.add_argument("--device", choices=["cpu", "cuda"], default="cpu")


def _cmd_info(args) -> int:
    from radiance import backend

    backend.use_variant(args.device)
    if args.data is None:
        for key, value in backend.describe().items():
            print(f"{key:13s} {value}")
        return 0
    from radiance.data import dataset

    print(dataset.describe(args.data))
    return 0


def _add_synth(sub):
    p = sub.add_parser("synth", help="render a ground-truth dataset of a built-in Mitsuba scene")
    p.add_argument("scene", nargs="?", help="scene name (see --list)")
    p.add_argument("out", nargs="?", help="output folder")
    p.add_argument("--list", action="store_true", help="list the scenes and exit")
    p.add_argument("--views", type=int, default=100, help="training views (default 100)")
    p.add_argument("--test-views", type=int, default=None, help="held-out views (default views // 4)")
    p.add_argument("--res", type=int, default=200, help="image width and height in pixels (default 200)")
    p.add_argument("--spp", type=int, default=None,
                   help="samples per pixel, a power of 4 (4, 16, 64, 256...); default the scene's own (256)")
    p.add_argument("--rig", choices=["orbit", "hemisphere", "forward"], default="hemisphere")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", choices=["cpu", "cuda"], default="cpu")


def _cmd_synth(args) -> int:
    from radiance import backend

    backend.use_variant(args.device)
    from radiance import synth

    if args.list:
        for name, description in synth.list_scenes():
            print(f"{name:12s} {description}")
        return 0
    if not args.scene or not args.out:
        raise InputError("radiance synth needs SCENE and OUT (radiance synth --list names the scenes)")
    test_views = args.views // 4 if args.test_views is None else args.test_views
    out = synth.synthesize(args.scene, args.out, views=args.views, test_views=test_views, res=args.res,
                           spp=args.spp, rig=args.rig, seed=args.seed)
    print(f"dataset written to {out}")
    return 0


def _add_poses(sub):
    p = sub.add_parser("poses", help="camera poses from photos (COLMAP): an LLFF / transforms.json dataset")
    p.add_argument("photos", help="folder of JPEG/PNG photos (never modified)")
    p.add_argument("--out", required=True, help="dataset folder to write (SCENE)")
    p.add_argument("--matcher", choices=["auto", "exhaustive", "sequential"], default="auto",
                   help="auto: sequential when consecutive photos overlap (frames of a walk or video), "
                        "else exhaustive (default auto)")
    p.add_argument("--max-size", type=int, default=None, metavar="PX",
                   help="longest image side SIFT sees, in pixels (default 1024)")
    cam = p.add_mutually_exclusive_group()
    cam.add_argument("--single-camera", dest="single_camera", action="store_true", default=True,
                     help="one shared camera for all photos (default)")
    cam.add_argument("--per-image-camera", dest="single_camera", action="store_false",
                     help="a pinhole camera (focal, centre) per photo, no lens distortion: zoom, or several "
                          "cameras of one image size")
    p.add_argument("--no-guided", dest="guided", action="store_false",
                   help="exhaustive matching without COLMAP's guided matching (faster; wide-baseline photos of an "
                        "unordered set may not register)")
    p.add_argument("--force", action="store_true", help="start over instead of reusing finished stages")


def _cmd_poses(args) -> int:
    from dataclasses import replace

    from radiance.poses import sfm as colmap

    opts = replace(colmap.PosesOptions(), matcher=args.matcher, single_camera=args.single_camera,
                   guided=args.guided, force=args.force)
    if args.max_size is not None:
        opts = replace(opts, max_size=args.max_size)
    print(colmap.format_summary(colmap.run_poses(args.photos, args.out, opts)))
    return 0


def positive(text: str) -> int:
    """argparse type: an integer >= 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _add_fit(sub):
    p = sub.add_parser("fit", help="fit a radiance field (voxel grid, or --model nerf) to a dataset folder")
    p.add_argument("data", nargs="?", help="dataset folder (LLFF, transforms.json, COLMAP or synth)")
    p.add_argument("--out", help="run folder (checkpoints, metrics, config)")
    p.add_argument("--resume", metavar="RUN", help="continue an interrupted run from its last checkpoint")
    p.add_argument("--preset", choices=["default", "tiny"], default="default")
    p.add_argument("--epochs", type=positive, help="epochs to train (default 20); with --resume, the new total")
    p.add_argument("--downscale", type=positive, help="train on images reduced N times by area averaging")
    p.add_argument("--holdout-every", type=positive, help="hold out every Nth image (overrides the format's split)")
    p.add_argument("--batch-rays", type=positive, help="rays per step")
    p.add_argument("--grid-res", type=positive, help="final voxels along the box's longest axis (default: one "
                                                      "voxel per pixel footprint at the object, at most 160)")
    p.add_argument("--background", choices=["auto", "white", "black", "learned"])
    p.add_argument("--tv", type=float, help="total-variation weight on the density grid (sparse captures)")
    p.add_argument("--exposure", action="store_true", default=None,
                   help="learn a colour scale and offset per photo (phones change exposure); held-out views "
                        "are rendered and scored without one")
    p.add_argument("--masks", metavar="DIR", help="per-photo object masks (white = object, <name>.png): fit the "
                                                   "object alone over a white background")
    p.add_argument("--outer-res", type=int, metavar="N",
                   help="background grid (cells per axis) for what lies outside the box: floor, walls, room; "
                        "0 = none (default: 64 for photos, 0 for renders with a known background)")
    p.add_argument("--distortion", type=float, help="distortion-loss weight (mip-NeRF 360; concentrates weights); default "
                   "0.01 with a background grid, else 0")
    p.add_argument("--entropy", type=float, help="weight of the entropy of each ray's box-only opacity (clears the "
                   "box's haze in front of the background grid); default 0.01 with a background grid, else 0")
    p.add_argument("--ndc", choices=["auto", "on", "off"],
                   help="model the scene in normalized device coordinates, samples linear in disparity out to "
                        "infinity (forward-facing captures, as LLFF); auto: on when every camera looks one way")
    p.add_argument("--seed", type=int)
    p.add_argument("--device", choices=["cpu", "cuda"])
    p.add_argument("--no-progress", action="store_true", help="no progress bar (epoch lines only)")
    p.add_argument("--model", choices=["grid", "nerf"], help="voxel grid (default) or the MLP NeRF baseline")
    p.add_argument("--budget", type=positive_float, metavar="MINUTES",
                   help="stop after this much training time (evaluates and checkpoints the partial epoch)")
    p.add_argument("--eval-every", type=positive, metavar="STEPS", help="also evaluate every STEPS steps")
    p.add_argument("--center", metavar="X,Y,Z", help="object centre (world) instead of where the optical axes meet "
                   "(write --center=-1,2,3 when X is negative)")
    p.add_argument("--radius", metavar="R", help="object region radius (world units): the box is centre +- R")
    p.add_argument("--up", metavar="X,Y,Z", help="world up direction instead of the cameras' mean up")
    nerf = p.add_argument_group("NeRF settings (--model nerf; defaults as in the paper)")
    for flag, kind, text in NERF_FLAGS:
        nerf.add_argument(flag, type=kind, metavar="X" if kind is positive_float else "N", help=text)


def positive_float(text: str) -> float:
    """argparse type: a number > 0."""
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


# flag, type, help; each sets cfg.nerf.<flag without --nerf- / -samples renamed> (see _fit_config)
NERF_FLAGS = (("--pos-freqs", positive, "position encoding frequencies (10)"),
              ("--dir-freqs", positive, "direction encoding frequencies (4)"),
              ("--nerf-layers", positive, "trunk layers (8)"), ("--nerf-width", positive, "trunk width (256)"),
              ("--nerf-skip", int, "trunk layer (0-based) after which the input is concatenated again (4)"),
              ("--dir-width", positive, "direction branch width (128)"),
              ("--coarse-samples", positive, "stratified samples per ray (64)"),
              ("--fine-samples", positive, "importance samples per ray (128)"),
              ("--nerf-lr", positive_float, "Adam learning rate (5e-4)"))
NERF_ATTRS = {"pos_freqs": "pos_freqs", "dir_freqs": "dir_freqs", "nerf_layers": "layers", "nerf_width": "width",
              "nerf_skip": "skip", "dir_width": "dir_width", "coarse_samples": "coarse_samples",
              "fine_samples": "fine_samples", "nerf_lr": "lr"}


def _fit_config(args):
    """RunConfig from a preset (or a resumed run's config.json) and the flags given."""
    from radiance.config import RunConfig

    if args.resume:
        if args.data or args.out or args.preset != "default":
            raise InputError("--resume RUN takes its data, folder and preset from RUN/config.json; drop DATA, "
                             "--out and --preset")
        cfg = RunConfig.load(Path(args.resume) / "config.json")
        if args.model is not None and args.model != cfg.model:
            raise InputError(f"--model cannot change on --resume ({args.resume} fits {cfg.model})")
    else:
        if not args.data or not args.out:
            raise InputError("radiance fit needs DATA and --out RUN (or --resume RUN)")
        model = args.model or "grid"
        cfg = RunConfig.tiny(model) if args.preset == "tiny" else RunConfig.default(model)
        cfg.data = str(Path(args.data).resolve())
    flags = {"downscale": (cfg, "downscale"), "holdout_every": (cfg, "holdout_every"), "device": (cfg, "device"),
             "epochs": (cfg.fit, "epochs"), "batch_rays": (cfg.fit, "batch_rays"), "seed": (cfg.fit, "seed"),
             "background": (cfg.fit, "background"), "tv": (cfg.fit, "tv_weight"),
             "distortion": (cfg.fit, "distortion_weight"), "entropy": (cfg.fit, "entropy_weight"),
             "grid_res": (cfg.field, "grid_res"),
             "budget": (cfg.fit, "budget_minutes"), "eval_every": (cfg.fit, "eval_every"),
             "outer_res": (cfg.field, "outer_res"), "ndc": (cfg.field, "ndc"), "masks": (cfg, "masks"),
             "exposure": (cfg.fit, "exposure")}
    flags.update({flag: (cfg.nerf, attr) for flag, attr in NERF_ATTRS.items()})
    only = {**{flag: "nerf" for flag in NERF_ATTRS}, "grid_res": "grid", "tv": "grid", "distortion": "grid",
            "entropy": "grid", "outer_res": "grid", "ndc": "grid"}
    for flag, (obj, attr) in flags.items():
        value = getattr(args, flag)
        if value is not None:
            if flag in only and only[flag] != cfg.model:
                raise InputError(f"--{flag.replace('_', '-')} applies to --model {only[flag]} only")
            if args.resume and flag not in ("epochs", "device", "budget"):
                raise InputError(f"--{flag.replace('_', '-')} cannot change on --resume; start a new run instead")
            setattr(obj, attr, value)
    _frame_flags(args, cfg)
    if args.masks is not None:
        cfg.masks = str(Path(args.masks).resolve())
    return cfg


def _frame_flags(args, cfg) -> None:
    """--center X,Y,Z, --radius R and --up X,Y,Z into cfg.frame; InputError naming the flag when malformed."""
    import math

    for flag, size in (("center", 3), ("radius", 1), ("up", 3)):
        text = getattr(args, flag)
        if text is None:
            continue
        if args.resume:
            raise InputError(f"--{flag} cannot change on --resume; start a new run instead")
        try:
            values = tuple(float(x) for x in text.split(","))
        except ValueError:
            values = ()
        ok = len(values) == size and all(math.isfinite(v) for v in values)
        ok = ok and (flag != "radius" or values[0] > 0) and (flag != "up" or any(values))
        if not ok:
            want = {"center": "3 numbers X,Y,Z", "radius": "a number > 0", "up": "3 numbers X,Y,Z, not all 0"}
            raise InputError(f"--{flag} must be {want[flag]} (world units), got {text!r}")
        setattr(cfg.frame, flag, values[0] if size == 1 else values)


def _cmd_fit(args) -> int:
    from radiance import backend

    cfg = _fit_config(args)
    run_dir = Path(args.resume or args.out)
    backend.use_variant(cfg.device)
    from radiance.data.dataset import load_dataset
    from radiance.train.fit import fit, latest_epoch, outer_resolution, uses_ndc
    from radiance.frame import describe as frame_text

    if args.resume and cfg.fit.epochs < latest_epoch(run_dir):
        raise InputError(f"{run_dir} already has {latest_epoch(run_dir)} epochs; --epochs must be at least that")

    check_writable(run_dir)
    dataset = load_dataset(cfg.data, downscale=cfg.downscale, holdout_every=cfg.holdout_every,
                           center=cfg.frame.center, radius=cfg.frame.radius, up=cfg.frame.up, masks=cfg.masks)
    print(f"scene frame: {frame_text(dataset.frame)}")
    if cfg.model == "grid":
        print("sampling: " + ("normalized device coordinates (linear in disparity, to infinity)"
                              if uses_ndc(cfg, dataset) else "world box" + (" + background grid"
                                                                          if outer_resolution(cfg, dataset) else "")))
    result = fit(dataset, cfg, run_dir, resume=bool(args.resume), progress=not args.no_progress)
    last = result.metrics[-1] if result.metrics else None
    if last:
        print(f"fitted {last.epoch} epochs: held-out PSNR {last.psnr:.2f} dB; run in {run_dir}")
    return 0


def _add_render(sub):
    p = sub.add_parser("render", help="render a fitted run: held-out views, depth, errors, orbit GIF")
    p.add_argument("run", help="run folder written by radiance fit")
    p.add_argument("--epoch", type=positive, help="checkpoint epoch (default: the newest)")
    p.add_argument("--orbit", action=argparse.BooleanOptionalAction, default=True, help="render the orbit GIF")
    p.add_argument("--frames", type=positive, help="orbit frames (default 120)")
    p.add_argument("--path", choices=["auto", "orbit", "spiral"], default="auto",
                   help="GIF camera path: orbit (inward-facing captures), spiral (forward-facing, LLFF-style); "
                        "auto picks from the cameras (default)")
    p.add_argument("--device", choices=["cpu", "cuda"])
    p.add_argument("--no-progress", action="store_true")


def _cmd_render(args) -> int:
    from radiance import backend

    backend.use_variant(args.device or "cpu")
    from radiance.render.views import render_run

    check_writable(Path(args.run))
    out = render_run(args.run, epoch=args.epoch, orbit=args.orbit, frames=args.frames,
                     progress=not args.no_progress, path=args.path)
    table = (out / "test" / "metrics.md").read_text().strip().splitlines()
    print(table[-1] if len(table) > 2 else "no held-out views")
    print(f"renders written to {out}")
    return 0


def _add_demo(sub):
    p = sub.add_parser("demo", help="synthesize the default scene, fit it and render the orbit GIF")
    p.add_argument("--out", default="out/demo", help="folder for the dataset and the run (default out/demo)")
    p.add_argument("--scene", default="table")
    p.add_argument("--epochs", type=int, default=8)
    p.add_argument("--views", type=int, default=40)
    p.add_argument("--res", type=int, default=100)


def _cmd_demo(args) -> int:
    out = Path(args.out)
    data, run = out / "data", out / "run"
    steps = []
    manifest = json.loads((data / "manifest.json").read_text()) if (data / "manifest.json").is_file() else {}
    if (manifest.get("scene"), manifest.get("width"), len(manifest.get("train", []))) != (args.scene, args.res,
                                                                                           args.views):
        steps.append(["synth", args.scene, str(data), "--views", str(args.views), "--res", str(args.res)])
    # The demo pins its grid (96, start 38) and takes 4k-ray batches: more, smaller steps for 100-pixel photos.
    shutil.rmtree(run, ignore_errors=True)  # the demo always fits afresh
    steps.append(["fit", str(data), "--out", str(run), "--epochs", str(args.epochs), "--grid-res", "96",
                  "--batch-rays", "4096"])
    steps.append(["render", str(run)])
    for argv in steps:
        print("radiance " + " ".join(argv))
        status = COMMANDS[argv[0]][1](build_parser().parse_args(argv))
        if status:
            return status
    print(f"orbit GIF: {run / 'render' / 'orbit.gif'}")
    return 0


def _add_report(sub):
    p = sub.add_parser("report", help="an HTML page (and Markdown) of a run or a comparison: capture, poses, "
                                      "training, results")
    p.add_argument("source", metavar="RUN_OR_COMPARE", help="run folder (radiance fit) or comparison folder "
                                                            "(radiance compare)")
    p.add_argument("--out", help="HTML file to write (default RUN_OR_COMPARE/report.html); the .md and the "
                                 "_files/ image folder go beside it")


def _cmd_report(args) -> int:
    from radiance.report import write_report

    html, md = write_report(args.source, args.out)
    print(f"report written to {html} (Markdown: {md})")
    return 0


def _add_run(sub):
    p = sub.add_parser("run", help="photos -> poses -> fit -> render -> report, skipping stages already up to date")
    p.add_argument("photos", help="folder of JPEG/PNG photos (never modified)")
    p.add_argument("--out", required=True, help="scene folder: dataset, run_<model>/ and report.html")
    p.add_argument("--model", choices=["grid", "nerf"], help="fit: voxel grid (default) or the MLP NeRF baseline")
    p.add_argument("--epochs", type=positive, help="epochs to train (default: the preset's)")
    size = p.add_mutually_exclusive_group()
    size.add_argument("--res", type=positive, metavar="PX",
                      help="train on images whose longest side is at most PX (a whole-number --downscale)")
    size.add_argument("--downscale", type=positive, help="train on images reduced N times")
    p.add_argument("--preset", choices=["default", "tiny"])
    p.add_argument("--matcher", choices=["auto", "exhaustive", "sequential"], help="poses: feature matching")
    p.add_argument("--max-size", type=positive, metavar="PX", help="poses: longest side SIFT sees")
    p.add_argument("--per-image-camera", action="store_true", help="poses: a camera per photo")
    p.add_argument("--no-guided", action="store_true", help="poses: exhaustive matching unguided")
    for flag, kind in (("--batch-rays", positive), ("--grid-res", positive), ("--outer-res", int),
                       ("--holdout-every", positive), ("--tv", float), ("--distortion", float),
                       ("--entropy", float), ("--seed", int), ("--budget", positive_float), ("--eval-every", positive)):
        p.add_argument(flag, type=kind, help=f"fit: as radiance fit {flag}")
    p.add_argument("--background", choices=["auto", "white", "black", "learned"], help="fit: background")
    p.add_argument("--ndc", choices=["auto", "on", "off"], help="fit: as radiance fit --ndc")
    p.add_argument("--masks", metavar="DIR", help="fit: per-photo object masks, as radiance fit --masks")
    p.add_argument("--exposure", action="store_true", help="fit: a learned exposure per photo")
    for flag, meta in (("--center", "X,Y,Z"), ("--radius", "R"), ("--up", "X,Y,Z")):
        p.add_argument(flag, metavar=meta, help=f"fit: scene frame, as radiance fit {flag}")
    p.add_argument("--device", choices=["cpu", "cuda"], help="fit and render: device")
    p.add_argument("--frames", type=positive, help="render: orbit frames")
    p.add_argument("--path", choices=["auto", "orbit", "spiral"], help="render: camera path of the GIF")
    p.add_argument("--no-orbit", action="store_true", help="render: no orbit GIF")
    p.add_argument("--no-progress", action="store_true", help="plain stage lines, no progress bars")


def _flags(args, names: tuple[str, ...], switches: tuple[str, ...] = ()) -> tuple[str, ...]:
    """Command-line words for the ``names`` options set in ``args`` and the ``switches`` turned on."""
    out = []
    for name in names:
        value = getattr(args, name)
        if value is not None:
            out.append(f"--{name.replace('_', '-')}={value}")  # one word: a value like -1,0,2 stays a value
    return tuple(out + [f"--{s.replace('_', '-')}" for s in switches if getattr(args, s)])


def _cmd_run(args) -> int:
    from radiance.pipeline import RunOptions, run_pipeline

    opts = RunOptions(Path(args.photos), Path(args.out), model=args.model, epochs=args.epochs, res=args.res,
                      poses_flags=_flags(args, ("matcher", "max_size"), ("per_image_camera", "no_guided")),
                      fit_flags=_flags(args, ("preset", "downscale", "batch_rays", "grid_res", "outer_res",
                                              "holdout_every", "tv", "distortion", "entropy", "ndc", "seed",
                                              "background", "budget", "eval_every", "device", "center", "radius",
                                              "up", "masks"),
                                        ("exposure",)),
                      render_flags=_flags(args, ("frames", "path", "device"), ("no_orbit",)),
                      progress=not args.no_progress)
    report = run_pipeline(opts, lambda argv: COMMANDS[argv[0]][1](build_parser().parse_args(argv)))
    print(f"report: {report}")
    return 0


def _add_compare(sub):
    p = sub.add_parser("compare", help="fit several models on one dataset; PSNR/SSIM, speed and memory side by side")
    p.add_argument("data", help="dataset folder")
    p.add_argument("--out", required=True, help="comparison folder: <model>/ runs, summary.md/json, plots")
    p.add_argument("--models", default="grid,nerf", help="models, comma-separated (default grid,nerf)")
    p.add_argument("--epochs", default="10,15,20", help="epochs to report, comma-separated (default 10,15,20)")
    p.add_argument("--budget", type=positive_float, metavar="MINUTES", help="training time per model at most")
    p.add_argument("--preset", choices=["default", "tiny"], default="default")
    p.add_argument("--eval-every", type=positive, metavar="STEPS", help="also evaluate every STEPS steps")
    p.add_argument("--downscale", type=positive, help="train on images reduced N times")
    p.add_argument("--device", choices=["cpu", "cuda"])
    p.add_argument("--no-progress", action="store_true")


def _cmd_compare(args) -> int:
    from radiance import backend
    from radiance.compare import compare, parse_epochs, parse_models

    models, epochs = parse_models(args.models), parse_epochs(args.epochs)
    backend.use_variant(args.device or "cpu")
    check_writable(Path(args.out))
    flags = list(_flags(args, ("eval_every", "downscale", "device")))
    out = compare(args.data, models, args.out, epochs, budget=args.budget, preset=args.preset,
                  flags={m: flags for m in models}, progress=not args.no_progress)
    summary = json.loads((out / "summary.json").read_text())
    for model, r in summary["runs"].items():
        print(f"{model}: {r['final']['psnr']:.2f} dB after {r['final']['train_s']:.1f} s of training "
              f"({r['epochs_trained']:.3g} epochs, {r['rays_per_s']:.0f} rays/s)")
    print(f"{summary['comparison']}: {summary['reason']}")
    print(f"summary written to {out / 'summary.md'}")
    return 0


def check_writable(folder: Path) -> None:
    """InputError unless ``folder`` exists as a writable folder or can be created."""
    probe = folder
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"cannot write to {folder} ({probe} is not a writable folder); choose another --out")


COMMANDS = {"info": (_add_info, _cmd_info), "synth": (_add_synth, _cmd_synth), "poses": (_add_poses, _cmd_poses),
            "fit": (_add_fit, _cmd_fit), "render": (_add_render, _cmd_render), "demo": (_add_demo, _cmd_demo),
            "report": (_add_report, _cmd_report), "run": (_add_run, _cmd_run),
            "compare": (_add_compare, _cmd_compare)}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="radiance", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for add, _ in COMMANDS.values():
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``radiance``; returns the exit status (0 ok, 2 bad input, 130 interrupted)."""
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command][1](args)
    except InputError as exc:
        print(f"radiance {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"radiance {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
