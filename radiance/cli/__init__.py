"""The ``radiance`` command: arguments -> settings -> stage calls. Bad input ends in one line, exit 2.

Exit statuses: 0 done; 2 bad input (InputError: one line ``radiance CMD: error: ...``); 1 a stage failed
on good input (StageError, one line); 130 / 143 interrupted by SIGINT / SIGTERM (what was done is kept).
``--debug`` prints the traceback instead of the one line. Result lines go to stdout; progress and
messages to stderr (radiance.log).
"""

from __future__ import annotations

import argparse
import sys
import traceback

from radiance import log as logs
from radiance.cli import commands, export, workflows
from radiance.cli.flags import Parser, UsageError, fit_config
from radiance.errors import InputError, Interrupted, StageError

__all__ = ["main", "build_parser", "fit_config", "COMMANDS"]

COMMANDS = {"info": (commands.add_info, commands.cmd_info), "synth": (commands.add_synth, commands.cmd_synth),
            "poses": (commands.add_poses, commands.cmd_poses), "fit": (commands.add_fit, commands.cmd_fit),
            "render": (commands.add_render, commands.cmd_render), "demo": (workflows.add_demo, workflows.cmd_demo),
            "report": (commands.add_report, commands.cmd_report), "run": (workflows.add_run, workflows.cmd_run),
            "compare": (workflows.add_compare, workflows.cmd_compare),
            "export": (export.add_export, export.cmd_export), "view": (commands.add_view, commands.cmd_view)}
DEBUG_HELP = "print the traceback of an error instead of its one-line message, and debug messages"


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="radiance", description="Radiance fields from photos: poses, fits, renders, reports.")
    parser.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    sub = parser.add_subparsers(dest="command", required=True)
    for add, _ in COMMANDS.values():
        add(sub)
    for command in sub.choices.values():  # also after the command: radiance fit ... --debug
        command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=DEBUG_HELP)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``radiance``; returns the exit status (see the module docstring)."""
    logs.configure()
    try:
        args = build_parser().parse_args(argv)
    except UsageError as exc:
        return _fail(exc.prog, exc, 2, "--debug" in (sys.argv[1:] if argv is None else argv))
    debug, name = args.debug, f"radiance {args.command}"
    logs.configure(debug)
    try:
        return COMMANDS[args.command][1](args)
    except InputError as exc:
        return _fail(name, exc, 2, debug)
    except StageError as exc:
        return _fail(name, exc, 1, debug)
    except Interrupted as exc:
        return _fail(name, exc, exc.exit_code, debug, "interrupted")
    except KeyboardInterrupt as exc:
        return _fail(name, exc, 130, debug, "interrupted")


def _fail(name: str, exc: BaseException, status: int, debug: bool, text: str | None = None) -> int:
    """Report ``exc`` on stderr (one line, or with ``debug`` its traceback); returns ``status``."""
    if debug:
        traceback.print_exception(exc, file=sys.stderr)
    elif text is not None:
        print(f"{name}: {text}", file=sys.stderr)
    else:
        cause = " (--debug shows its cause)" if isinstance(exc, StageError) and exc.__cause__ is not None else ""
        print(f"{name}: error: {exc}{cause}", file=sys.stderr)
    return status
