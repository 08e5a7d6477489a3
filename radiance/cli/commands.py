"""The single-stage commands: info, synth, poses, fit, render, report, view. Each is an ``add_*`` (its
parser) and a ``cmd_*`` (arguments -> checks -> one typed stage call -> result lines on stdout)."""

from __future__ import annotations

from pathlib import Path

from radiance.cli.flags import (add_poses_flags, add_preset_flag, add_render_flags, add_setting_flags, arg_type,
                                fit_config, poses_options)
from radiance.errors import InputError
from radiance.files import check_writable
from radiance.settings import positive_int, whole_number
from radiance.synth import RIGS

DEVICES = ("cpu", "cuda")


def add_info(sub):
    p = sub.add_parser("info", help="describe the backend, or a dataset folder")
    p.add_argument("data", nargs="?", help="dataset folder to describe (LLFF, transforms.json, COLMAP, synth)")
    p.add_argument("--device", choices=DEVICES, default="cpu")


def cmd_info(args) -> int:
    from radiance import backend

    backend.use_variant(args.device)
    if args.data is None:
        for key, value in backend.describe().items():
            print(f"{key:13s} {value}")
        return 0
    from radiance.data import describe

    print(describe(args.data))
    return 0


def add_synth(sub):
    p = sub.add_parser("synth", help="render a ground-truth dataset of a built-in Mitsuba scene")
    p.add_argument("scene", nargs="?", help="scene name (see --list)")
    p.add_argument("out", nargs="?", help="output folder (replaced only when it holds an earlier synth dataset "
                                          "and nothing else)")
    p.add_argument("--list", action="store_true", help="list the scenes and exit")
    p.add_argument("--views", type=arg_type(positive_int), default=100, help="training views (default 100)")
    p.add_argument("--test-views", type=arg_type(whole_number), default=None,
                   help="held-out views (default views // 4)")
    p.add_argument("--res", type=arg_type(positive_int), default=200,
                   help="image width and height in pixels, at least 8 (default 200)")
    p.add_argument("--spp", type=arg_type(positive_int), default=None,
                   help="samples per pixel, a power of 4 (4, 16, 64, 256...); default the scene's own (256)")
    p.add_argument("--rig", choices=list(RIGS), default="hemisphere",
                   help="camera rig: two rings and a ring between them, a hemisphere (as NeRF-synthetic), "
                        "LLFF-like forward-facing, or a 90-degree arc in front of a wall (default hemisphere)")
    p.add_argument("--seed", type=arg_type(whole_number), default=0, help="seeds the rig and the renders (default 0)")
    p.add_argument("--device", choices=DEVICES, default="cpu")


def cmd_synth(args) -> int:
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


def add_poses(sub):
    p = sub.add_parser("poses", help="camera poses from photos (COLMAP): an LLFF / transforms.json dataset")
    p.add_argument("photos", help="folder of JPEG/PNG photos, or a video (MP4, MOV...); never modified")
    p.add_argument("--out", required=True, help="dataset folder to write (SCENE)")
    add_poses_flags(p)
    p.add_argument("--force", action="store_true", help="start over instead of reusing finished stages")


def cmd_poses(args) -> int:
    from radiance.poses import format_summary, run_poses

    opts = poses_options(args, force=args.force)
    check_writable(Path(args.out))
    print(format_summary(run_poses(args.photos, args.out, opts)))
    return 0


def add_fit(sub):
    p = sub.add_parser("fit", help="fit a radiance field (voxel grid, or --model nerf) to a dataset folder")
    p.add_argument("data", nargs="?", help="dataset folder (LLFF, transforms.json, COLMAP or synth)")
    p.add_argument("--out", help="run folder (checkpoints, metrics, config)")
    p.add_argument("--resume", metavar="RUN", help="continue an interrupted run from its last checkpoint (it keeps "
                                                   "its settings but --epochs, --budget and --device)")
    add_preset_flag(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar (epoch lines only)")
    p.add_argument("--view", action="store_true", help="watch the fit in the browser (as radiance view), and "
                                                       "keep showing the run after it, until Ctrl-C")
    add_viewer_flags(p)
    add_setting_flags(p)


def cmd_fit(args) -> int:
    from radiance.stages import check_fit_target, fit_summary, run_fit

    cfg = fit_config(args)
    run_dir = Path(args.resume or args.out)
    check_fit_target(cfg, run_dir, resume=bool(args.resume))
    if args.view:
        return _fit_in_view(args, cfg, run_dir)
    result = run_fit(cfg, run_dir, resume=bool(args.resume), progress=not args.no_progress, announce=print)
    print(fit_summary(result, run_dir))
    return 0


def _fit_in_view(args, cfg, run_dir: Path) -> int:
    """``radiance fit --view``: the fit drawn in the viewer as it trains, then the run, until Ctrl-C (a Ctrl-C
    during the fit interrupts it, as without --view)."""
    from radiance import backend
    from radiance.stages import fit_summary, run_fit

    backend.use_variant(cfg.device)
    from radiance.export.fitted import load_fitted
    from radiance.view.live import LiveView
    from radiance.view.viewer import Viewer

    with Viewer(args.host, args.port, args.view_res) as viewer:
        print(f"viewer at {viewer.url}", flush=True)
        result = run_fit(cfg, run_dir, resume=bool(args.resume), progress=not args.no_progress, announce=print,
                         on_step=LiveView(viewer))
        print(fit_summary(result, run_dir))
        _serve(viewer, load_fitted(run_dir), f"viewer at {viewer.url} shows the run; Ctrl-C stops it")
    return 0


def add_render(sub):
    p = sub.add_parser("render", help="render a fitted run: held-out views, depth, errors, orbit GIF")
    p.add_argument("run", help="run folder written by radiance fit (the renders go into RUN/render/)")
    p.add_argument("--epoch", type=arg_type(positive_int), help="checkpoint epoch (default: the newest)")
    add_render_flags(p)
    p.add_argument("--device", choices=DEVICES, default="cpu", help="device to render on (default cpu)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def cmd_render(args) -> int:
    from radiance.stages import check_render_target, run_render

    run_dir = Path(args.run)
    check_render_target(run_dir)
    out, metrics = run_render(run_dir, args.device, epoch=args.epoch, orbit=args.orbit, frames=args.frames,
                              path=args.path, progress=not args.no_progress)
    print(metrics)
    print(f"renders written to {out}")
    return 0


def add_report(sub):
    p = sub.add_parser("report", help="an HTML page (and Markdown) of a run or a comparison: capture, poses, "
                                      "training, results")
    p.add_argument("source", metavar="RUN_OR_COMPARE", help="run folder (radiance fit) or comparison folder "
                                                            "(radiance compare)")
    p.add_argument("--out", help="HTML file to write (default RUN_OR_COMPARE/report.html); the .md and the "
                                 "_files/ image folder go beside it")


def cmd_report(args) -> int:
    from radiance.report import write_report

    html, md = write_report(args.source, args.out)
    print(f"report written to {html} (Markdown: {md})")
    return 0


def port_number(text: str) -> int:
    """A TCP port, 0 to 65535."""
    value = whole_number(text)
    if value > 65535:
        raise ValueError(f"must be a port number from 0 to 65535, got {text}")
    return value


def add_viewer_flags(p, res_flag: str = "--view-res"):
    p.add_argument("--port", type=arg_type(port_number), default=8080,
                   help="viewer port (default 8080; the next free one when taken; 0: any free port)")
    p.add_argument("--host", default="127.0.0.1", help="address the viewer listens on (default 127.0.0.1, this "
                                                      "machine only; 0.0.0.0 for every network interface)")
    p.add_argument(res_flag, dest="view_res", type=arg_type(positive_int), default=512, metavar="PX",
                   help="long side of the viewer's frame once the camera rests (default 512; 128 while it moves)")


def add_view(sub):
    p = sub.add_parser("view", help="look around a fitted run in the browser (viser): orbit, pan, zoom; its "
                                    "cameras with their photos, sparse points, box; a slider over checkpoints")
    p.add_argument("run", help="run folder written by radiance fit")
    p.add_argument("--epoch", type=arg_type(positive_int), help="checkpoint epoch shown first (default: the "
                                                                "newest)")
    add_viewer_flags(p, "--res")
    p.add_argument("--device", choices=DEVICES, default="cpu", help="device to render on (default cpu)")


def cmd_view(args) -> int:
    from radiance import backend

    backend.use_variant(args.device)
    from radiance.export.fitted import load_fitted
    from radiance.view.viewer import Viewer

    fitted = load_fitted(args.run, args.epoch)  # a folder that is no run is refused before anything is served
    with Viewer(args.host, args.port, args.view_res) as viewer:
        _serve(viewer, fitted, f"viewer at {viewer.url}; Ctrl-C stops it")
    return 0


def _serve(viewer, fitted, line: str) -> None:
    """Print ``line`` and serve ``fitted`` in ``viewer`` until Ctrl-C or SIGTERM, which is how a viewer is meant
    to end (exit 0). The signal is noted, not raised, and the loop stops between frames (radiance.train.signals:
    a KeyboardInterrupt inside a Dr.Jit launch can crash the process)."""
    from radiance.train.signals import stop_requests
    from radiance.view.serve import serve_run

    with stop_requests() as request:
        print(line, flush=True)
        serve_run(viewer, fitted, stop=lambda: request.signum != 0)
    print("viewer stopped")
