"""Command-line flags built from their one definition: the setting flags from the config dataclasses'
metadata (radiance.settings), and the poses, render and preset flags that several commands share.

Argument errors are one line (``UsageError``, exit 2) instead of argparse's usage block.
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass, replace
from pathlib import Path

from radiance.config import RunConfig
from radiance.errors import InputError
from radiance.settings import MODELS, Flag, flag_of, positive_int, whole_number

PRESETS = {"default": RunConfig.default, "tiny": RunConfig.tiny}
GROUPS = {"grid": "voxel-grid settings (--model grid only)",
          "nerf": "NeRF settings (--model nerf only; defaults as in the paper)"}


class UsageError(InputError):
    """A command line that argparse refused; ``prog`` names the command ("radiance fit")."""

    def __init__(self, prog: str, message: str):
        super().__init__(message)
        self.prog = prog


class Parser(argparse.ArgumentParser):
    """argparse, but a bad command line raises UsageError (one line) instead of printing the usage."""

    def error(self, message):
        raise UsageError(self.prog, f"{message} (`{self.prog} --help` lists the arguments)")


def arg_type(parse):
    """argparse ``type`` of a settings parser: its ValueError's reason becomes argparse's message."""
    def convert(text: str):
        try:
            return parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    convert.__name__ = parse.__name__
    return convert


# ---------------------------------------------------------------- setting flags (RunConfig metadata)

@dataclass(frozen=True)
class SettingFlag:
    """A RunConfig field that has a flag. part: the sub-config holding it ("fit", "field", ...), None for
    RunConfig's own fields; attr: the field's name."""

    part: str | None
    attr: str
    flag: Flag

    @property
    def name(self) -> str:
        return self.flag.name or "--" + self.attr.replace("_", "-")

    @property
    def dest(self) -> str:
        return self.name[2:].replace("-", "_")

    def owner(self, cfg: RunConfig):
        """The object in ``cfg`` that holds this field."""
        return cfg if self.part is None else getattr(cfg, self.part)

    def default(self, model: str):
        """The field's value in ``model``'s default preset."""
        return getattr(self.owner(RunConfig.default(model)), self.attr)


def setting_flags() -> tuple[SettingFlag, ...]:
    """Every RunConfig field (two levels) that has a flag, in declaration order."""
    found = []
    for f in dataclasses.fields(RunConfig):
        if dataclasses.is_dataclass(f.default_factory):
            found += [SettingFlag(f.name, g.name, flag_of(g)) for g in dataclasses.fields(f.default_factory)
                      if flag_of(g)]
        elif flag_of(f):
            found.append(SettingFlag(None, f.name, flag_of(f)))
    return tuple(found)


def shown(value) -> str:
    """A setting's value as help and messages write it."""
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, tuple):
        return ",".join(f"{v:g}" for v in value)
    return str(value)


def help_text(s: SettingFlag, prefix: str = "", default: str | None = None) -> str:
    """``s``'s help with its default: ``default``, else the declared default_text, else each model's
    default-preset value."""
    if default is None and s.flag.default_text is not None:
        default = s.flag.default_text
    elif default is None:
        models = [s.flag.model] if s.flag.model else list(MODELS)
        values = {m: s.default(m) for m in models}
        first = values[models[0]]
        default = shown(first) + "".join(f"; {shown(v)} with --model {m}" for m, v in values.items() if v != first)
    return f"{prefix}{s.flag.help} (default {default})".replace("%", "%%")


def add_setting_flags(parser: argparse.ArgumentParser, prefix: str = "", skip: tuple[str, ...] = (),
                      defaults: dict[str, str] | None = None) -> None:
    """Add a flag for every setting (but those whose dest is in ``skip``); each defaults to None: not given.

    prefix: put before each help text (``radiance run`` says which stage a flag is for); defaults: dest ->
    the default its help states, for a command that fills in its own (``radiance run``'s schedule).
    """
    groups = {m: parser.add_argument_group(title) for m, title in GROUPS.items()}
    for s in setting_flags():
        if s.dest in skip:
            continue
        where = groups[s.flag.model] if s.flag.model else parser
        kwargs = {"dest": s.dest, "default": None, "help": help_text(s, prefix, (defaults or {}).get(s.dest))}
        if s.flag.choices:
            where.add_argument(s.name, choices=s.flag.choices, **kwargs)
        elif s.flag.parse is None:
            where.add_argument(s.name, action="store_true", **kwargs)
        else:
            metavar = s.flag.metavar or ("N" if s.flag.parse in (positive_int, whole_number) else "X")
            where.add_argument(s.name, type=arg_type(s.flag.parse), metavar=metavar, **kwargs)


def apply_settings(cfg: RunConfig, args: argparse.Namespace, resume: bool = False,
                   models: tuple[str, ...] = ()) -> None:
    """Set the settings given in ``args`` on ``cfg``; InputError for one that does not apply to cfg.model
    or (``resume``) one that would change a setting a resumed run keeps.

    models: every model the command fits (compare): a flag of another of them is left to that model's config.
    """
    for s in setting_flags():
        value = getattr(args, s.dest, None)
        if value is None or (s.flag.model in models and s.flag.model != cfg.model):
            continue
        if s.flag.model and s.flag.model != cfg.model:
            raise InputError(f"{s.name} applies to --model {s.flag.model} only")
        current = getattr(s.owner(cfg), s.attr)
        if resume and not s.flag.on_resume and value != current:
            raise InputError(f"{s.name} cannot change on --resume (the run has {shown(current)}); start a new run "
                             "instead")
        setattr(s.owner(cfg), s.attr, value)


def add_preset_flag(parser: argparse.ArgumentParser, prefix: str = "") -> None:
    parser.add_argument("--preset", choices=tuple(PRESETS), default="default",
                        help=f"{prefix}settings to start from: default, or tiny (seconds-long fits of 32-pixel "
                             "scenes, for tests)")


def preset_config(args: argparse.Namespace, model: str | None = None, models: tuple[str, ...] = ()) -> RunConfig:
    """``args.preset``'s RunConfig for ``model`` (default: --model, else grid) with the settings given
    (``models``: see apply_settings)."""
    cfg = PRESETS[args.preset](model or getattr(args, "model", None) or "grid")
    apply_settings(cfg, args, models=models)
    return cfg


def fit_config(args: argparse.Namespace) -> RunConfig:
    """``radiance fit``'s RunConfig: a preset (or the resumed run's config.json) and the setting flags."""
    if args.resume:
        if args.data or args.out or args.preset != "default":
            raise InputError("--resume RUN takes its data, folder and preset from RUN/config.json; drop DATA, "
                             "--out and --preset")
        cfg = RunConfig.load(Path(args.resume) / "config.json")
        apply_settings(cfg, args, resume=True)
        return cfg
    if not args.data or not args.out:
        raise InputError("radiance fit needs DATA and --out RUN (or --resume RUN)")
    cfg = preset_config(args)
    cfg.data = str(Path(args.data).resolve())
    return cfg


# ---------------------------------------------------------------- poses and render flags

def add_poses_flags(parser: argparse.ArgumentParser, prefix: str = "") -> None:
    """``radiance poses``'s settings (PosesOptions), each None when not given."""
    from radiance.poses import PosesOptions

    parser.add_argument("--matcher", choices=["auto", "exhaustive", "sequential"],
                        help=f"{prefix}auto: sequential when consecutive photos overlap (frames of a walk or "
                             f"video), else exhaustive (default {PosesOptions.matcher})")
    parser.add_argument("--max-size", type=arg_type(positive_int), metavar="PX",
                        help=f"{prefix}longest image side SIFT sees, in pixels (default {PosesOptions.max_size})")
    cam = parser.add_mutually_exclusive_group()
    cam.add_argument("--single-camera", dest="single_camera", action="store_true", default=None,
                     help=f"{prefix}one shared camera for all photos (default)")
    cam.add_argument("--per-image-camera", dest="single_camera", action="store_false",
                     help=f"{prefix}a pinhole camera (focal, centre) per photo, no lens distortion: zoom, or "
                          "several cameras of one image size")
    parser.add_argument("--no-guided", dest="guided", action="store_false", default=None,
                        help=f"{prefix}exhaustive matching without COLMAP's guided matching (faster; wide-baseline "
                             "photos of an unordered set may not register)")
    parser.add_argument("--video-frames", type=arg_type(positive_int), metavar="N",
                        help=f"{prefix}PHOTOS is a video: keep the sharpest frame of each of N even windows, written "
                             f"into SCENE/frames (default {PosesOptions.video_frames})")


def poses_options(args: argparse.Namespace, force: bool = False):
    """The PosesOptions of the poses flags given in ``args``."""
    from radiance.poses import PosesOptions

    given = {k: getattr(args, k) for k in ("matcher", "max_size", "single_camera", "guided", "video_frames")
             if getattr(args, k) is not None}
    return replace(PosesOptions(), force=force, **given)


def add_render_flags(parser: argparse.ArgumentParser, prefix: str = "") -> None:
    """``radiance render``'s GIF flags: --orbit/--no-orbit, --frames, --path."""
    parser.add_argument("--orbit", action=argparse.BooleanOptionalAction, default=True,
                        help=f"{prefix}render the orbit GIF (default on)")
    parser.add_argument("--frames", type=arg_type(positive_int), metavar="N",
                        help=f"{prefix}frames of the GIF (default the run's: 120; 8 with --preset tiny)")
    parser.add_argument("--path", type=arg_type(render_path), default="auto", metavar="PATH",
                        help=f"{prefix}camera path of the GIF and MP4: orbit (inward-facing captures), spiral "
                             "(forward-facing, LLFF-style), cameras (a smooth path through the photos' cameras in "
                             "name order), or a nerfstudio camera_path.json (its own size, frames and fps); auto "
                             "picks orbit or spiral from the cameras (default)")


def render_path(text: str) -> str:
    """--path: a path kind (radiance.render.paths.PATH_KINDS), or a .json file made absolute (read later)."""
    from radiance.render.paths import PATH_KINDS, is_path_file

    if text in PATH_KINDS:
        return text
    if is_path_file(text):
        return str(Path(text).resolve())
    raise ValueError(f"must be {', '.join(PATH_KINDS)} or a camera_path.json file, got {text!r}")
