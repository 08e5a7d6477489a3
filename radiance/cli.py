"""The ``radiance`` command: arguments -> settings -> stage calls. Bad input ends in one line, exit 2."""

from __future__ import annotations

import argparse
import sys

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
    from radiance import dataset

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
    p.add_argument("--spp", type=int, default=None, help="samples per pixel (default: the scene's own)")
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


COMMANDS = {"info": (_add_info, _cmd_info), "synth": (_add_synth, _cmd_synth)}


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
