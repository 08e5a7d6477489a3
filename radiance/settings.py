"""How a config field shows up on the command line, declared beside the field itself.

A config dataclass (radiance.config) declares each field with ``setting(...)``: a user-facing flag with
its help, parser, choices, the model it applies to and whether ``radiance fit --resume`` may change it,
or with ``internal(...)``: tuned in code and saved with the run, never a flag. The commands build their
flags from this metadata (radiance.cli.flags), so a setting is declared once.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

MODELS = ("grid", "nerf")


@dataclass(frozen=True)
class Flag:
    """The command-line side of one setting.

    name: the flag ("--tv"); None: the field's name, "--" and dashes for underscores.
    help: what the setting does, for --help (the default is appended: default_text, else the value of
        each model's default preset).
    parse: text -> value, raising ValueError with a readable reason; None for a switch (``--exposure``,
        sets True) or for choices. choices: the allowed words.
    model: "grid" or "nerf" when the setting applies to that model only.
    on_resume: whether ``radiance fit --resume`` may change it (the others are fixed by the run).
    metavar: the value's name in --help (default: N, X or the choices).
    """

    help: str
    name: str | None = None
    parse: Callable[[str], Any] | None = None
    choices: tuple[str, ...] = ()
    model: str | None = None
    on_resume: bool = False
    default_text: str | None = None
    metavar: str | None = None

    def __post_init__(self):
        if self.model is not None and self.model not in MODELS:
            raise ValueError(f"unknown model {self.model!r}")
        if self.parse is not None and self.choices:
            raise ValueError("a setting takes parse or choices, not both")


def setting(default, help: str, **flag) -> Any:
    """A dataclass field with a command-line flag; ``flag``: the other Flag attributes."""
    return dataclasses.field(default=default, metadata={"flag": Flag(help=help, **flag)})


def internal(default) -> Any:
    """A dataclass field that is no flag: set in code (a preset, a resolved value) and saved with the run."""
    return dataclasses.field(default=default, metadata={"internal": True})


def flag_of(field: dataclasses.Field) -> Flag | None:
    """The Flag declared on ``field``, or None for an internal one."""
    return field.metadata.get("flag")


# ---------------------------------------------------------------- parsers (text -> value, ValueError)

def _number(text: str, kind, what: str):
    try:
        value = kind(text)
    except ValueError:
        raise ValueError(f"must be {what}, got {text!r}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"must be {what}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = _number(text, int, "a positive integer")
    if value < 1:
        raise ValueError(f"must be a positive integer, got {text}")
    return value


def whole_number(text: str) -> int:
    """An integer >= 0."""
    value = _number(text, int, "a whole number >= 0")
    if value < 0:
        raise ValueError(f"must be a whole number >= 0, got {text}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _number(text, float, "a positive number")
    if not value > 0:
        raise ValueError(f"must be a positive number, got {text}")
    return value


def weight(text: str) -> float:
    """A finite number >= 0 (a loss weight)."""
    value = _number(text, float, "a number >= 0")
    if value < 0:
        raise ValueError(f"must be a number >= 0, got {text}")
    return value


def vector3(text: str) -> tuple[float, float, float]:
    """'X,Y,Z' -> three finite numbers (world units)."""
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"must be 3 numbers X,Y,Z (world units), got {text!r}")
    return values


def direction(text: str) -> tuple[float, float, float]:
    """'X,Y,Z' -> three finite numbers, not all 0."""
    values = vector3(text)
    if not any(values):
        raise ValueError(f"must be 3 numbers X,Y,Z, not all 0, got {text!r}")
    return values


def radius(text: str) -> float:
    """A finite number > 0 (world units)."""
    try:
        return positive_float(text)
    except ValueError:
        raise ValueError(f"must be a number > 0 (world units), got {text!r}") from None


def folder(text: str) -> str:
    """A folder path, made absolute (a run may be resumed from another working directory)."""
    return str(Path(text).resolve())
