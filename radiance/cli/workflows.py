"""The commands that chain stages: demo (synth -> fit -> render), run (photos -> ... -> report) and compare
(one fit per model). Every argument is checked before anything is written or deleted."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from radiance.cli.flags import (add_poses_flags, add_preset_flag, add_render_flags, add_setting_flags, arg_type,
                                poses_options, preset_config)
from radiance.errors import InputError
from radiance.files import check_writable
from radiance.schedule import DEFAULT_LONG_SIDE_PX, EPOCHS_RULE, RUN_BUDGET_MINUTES, RUN_EPOCH_RAYS
from radiance.settings import positive_int

log = logging.getLogger(__name__)
DEMO_GRID = {"grid_res": 96, "batch_rays": 4096}  # pinned grid, 4k-ray batches: more, smaller steps for 100-px photos
RUN_DEFAULTS = {  # radiance run's own defaults (radiance.schedule), as its --help states them
    "downscale": (f"the whole number that brings the photos' longest side nearest {DEFAULT_LONG_SIDE_PX} px, or a "
                  f"larger one where an epoch would exceed {RUN_EPOCH_RAYS / 1e6:g} M rays"),
    "budget": f"{RUN_BUDGET_MINUTES:g} minutes",
    "epochs": ("as many as the budget holds at the rate these cores are measured to train at, at most the dataset's ("
               f"{EPOCHS_RULE}; tiny: its own 6)")}


def add_demo(sub):
    p = sub.add_parser("demo", help="synthesize the default scene, fit it and render the orbit GIF")
    p.add_argument("--out", default="out/demo", help="folder for the dataset (OUT/data) and the run (OUT/run), "
                                                     "default out/demo")
    p.add_argument("--scene", default="table", help="built-in scene (radiance synth --list; default table)")
    p.add_argument("--epochs", type=arg_type(positive_int), default=8, help="epochs to train (default 8)")
    p.add_argument("--views", type=arg_type(positive_int), default=40, help="training views (default 40)")
    p.add_argument("--res", type=arg_type(positive_int), default=100,
                   help="image width and height in pixels, at least 8 (default 100)")


def cmd_demo(args) -> int:
    from radiance import backend, synth
    from radiance.config import RunConfig
    from radiance.stages import clear_run, fit_summary, run_fit, run_render

    test_views = args.views // 4
    synth.check_args(args.scene, args.views, test_views, args.res, None, "hemisphere")
    out = Path(args.out)
    data, run = out / "data", out / "run"
    check_writable(out)
    cfg = RunConfig.default()
    cfg.data, cfg.fit.epochs = str(data.resolve()), args.epochs
    cfg.field.grid_res, cfg.fit.batch_rays = DEMO_GRID["grid_res"], DEMO_GRID["batch_rays"]
    clear_run(run, cfg.data, "radiance demo")  # the demo always fits afresh, but only over its own run
    backend.use_variant(cfg.device)
    manifest = json.loads((data / "manifest.json").read_text()) if (data / "manifest.json").is_file() else {}
    if (manifest.get("scene"), manifest.get("width"), len(manifest.get("train", []))) != (args.scene, args.res,
                                                                                           args.views):
        log.info(f"synth: {args.scene}, {args.views} + {test_views} views at {args.res} px into {data}")
        synth.synthesize(args.scene, data, views=args.views, test_views=test_views, res=args.res)
    log.info(f"fit: {args.epochs} epochs into {run}")
    log.info(fit_summary(run_fit(cfg, run, resume=False, progress=True, announce=log.info), run))
    log.info("render: held-out views and the orbit GIF")
    _, metrics = run_render(run, cfg.device)
    log.info(metrics)
    print(f"orbit GIF: {run / 'render' / 'orbit.gif'}")
    return 0


def add_run(sub):
    p = sub.add_parser("run", help="photos -> poses -> fit -> render -> report, skipping stages already up to date")
    p.add_argument("photos", help="folder of JPEG/PNG photos, or a video (MP4, MOV...); never modified")
    p.add_argument("--out", required=True, help="scene folder: dataset, run_<model>/ and report.html")
    p.add_argument("--res", type=arg_type(positive_int), metavar="PX",
                   help="fit: train on images whose longest side is at most PX (a whole-number --downscale; "
                        f"default: the downscale nearest {DEFAULT_LONG_SIDE_PX} px, or coarser where an epoch would "
                        f"exceed {RUN_EPOCH_RAYS / 1e6:g} M rays)")
    add_preset_flag(p, "fit: ")
    add_setting_flags(p, "fit: ", defaults=RUN_DEFAULTS)
    add_poses_flags(p, "poses: ")
    add_render_flags(p, "render: ")
    p.add_argument("--no-progress", action="store_true", help="plain stage lines, no progress bars")


def cmd_run(args) -> int:
    """The default schedule (radiance.schedule) fills in what the flags leave: the resolution, a
    RUN_BUDGET_MINUTES budget and, but with --preset tiny, the epochs that budget holds."""
    from radiance.pipeline import RenderOptions, RunOptions, run_pipeline
    from radiance.render.paths import path_frames

    if args.res is not None and args.downscale is not None:
        raise InputError("give --res or --downscale, not both")
    path_frames(args.path, args.frames)  # a bad camera_path.json is refused before any stage runs
    fit = preset_config(args)
    if args.budget is None:
        fit.fit.budget_minutes = RUN_BUDGET_MINUTES
    opts = RunOptions(Path(args.photos), Path(args.out), poses=poses_options(args), fit=fit, res=args.res,
                      auto_downscale=args.res is None and args.downscale is None,
                      auto_epochs=args.epochs is None and args.preset == "default",
                      render=RenderOptions(orbit=args.orbit, frames=args.frames, path=args.path),
                      progress=not args.no_progress)
    report = run_pipeline(opts)
    print(f"report: {report}")
    return 0


def add_compare(sub):
    p = sub.add_parser("compare", help="fit several models on one dataset; PSNR/SSIM, speed and memory side by side")
    p.add_argument("data", help="dataset folder")
    p.add_argument("--out", required=True, help="comparison folder: <model>/ runs, summary.md/json, plots")
    p.add_argument("--models", default="grid,nerf", help="models, comma-separated (default grid,nerf)")
    p.add_argument("--epochs", default="10,15,20", help="epochs to report, comma-separated (default 10,15,20); "
                                                        "each model trains the largest")
    add_preset_flag(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_setting_flags(p, skip=("model", "epochs"))  # --models and --epochs above; a model's own flags reach it


def cmd_compare(args) -> int:
    from radiance.compare import compare, parse_epochs, parse_models

    models, epochs = parse_models(args.models), parse_epochs(args.epochs)
    configs = {model: preset_config(args, model, tuple(models)) for model in models}
    check_writable(Path(args.out))
    out = compare(args.data, configs, args.out, epochs, progress=not args.no_progress)
    summary = json.loads((out / "summary.json").read_text())
    for model, r in summary["runs"].items():
        print(f"{model}: {r['final']['psnr']:.2f} dB after {r['final']['train_s']:.1f} s of training "
              f"({r['epochs_trained']:.3g} epochs, {r['rays_per_s']:.0f} rays/s)")
    print(f"{summary['comparison']}: {summary['reason']}")
    print(f"summary written to {out / 'summary.md'}")
    return 0
