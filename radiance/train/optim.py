"""The optimizer: Adam over a model's parameters and the trainer's own (learned background, per-photo
exposure), its learning rates, the background colour it holds, and the one adapter that reads and writes
Adam's moments.

Dr.Jit keeps each parameter's Adam state in a private tuple, ``opt.state[key] = (value, promoted, lr,
(t, m, v, v_max))``: t the UInt32 step count, m and v the first and second moment estimates (flat arrays
of the parameter's size), v_max AMSGrad's (None here). adam_moments / set_adam_moments are the only code
that knows this layout; tests/train/test_optim.py pins it, so a Dr.Jit upgrade that changes it fails there.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np
from drjit.opt import Adam

from radiance.field.volume import sigmoid
from radiance.train.model import Model, decay_scale

EXTRA_KEYS = ("background", "exposure")  # optimised beside the field, saved as plain arrays


@dataclass(frozen=True)
class Moments:
    """Adam's state of one parameter: t (steps taken), m and v: (size,) float32 first and second moments."""

    t: int
    m: np.ndarray
    v: np.ndarray


def make_optimizer(model: Model, params: dict, background, n_photos: int = 0) -> Adam:
    """Adam over the field's parameters, plus the learned background colour and, with cfg.fit.exposure,
    a log-scale and offset (3 + 3 floats) per training photo (n_photos)."""
    opt = Adam(lr=model.cfg.fit.lr_mlp)
    for key, value in params.items():
        opt[key] = value
    if background == "learned":
        opt["background"] = dr.zeros(mi.Float, 3)
    if model.cfg.fit.exposure and n_photos:
        opt["exposure"] = dr.zeros(mi.Float, 6 * n_photos)
    set_learning_rates(opt, model, 0.0)
    return opt


def set_learning_rates(opt: Adam, model: Model, progress: float) -> None:
    """The model's rates at ``progress`` (fraction of all steps); the trainer's own parameters take 10x
    the model's base rate, decayed the same way."""
    rates = model.learning_rates(progress)
    scale = decay_scale(model.cfg.fit, progress)
    for key in EXTRA_KEYS:
        if key in opt:
            rates[key] = model.base_lr * 10 * scale
    opt.set_learning_rate(rates)


def background_color(opt: Adam, fixed) -> mi.Array3f:
    """Array3f (width 1) background: the fixed colour, or sigmoid of the learned logits in ``opt``."""
    if fixed != "learned":
        return mi.Array3f(*fixed)
    logits = opt["background"]
    return sigmoid(mi.Array3f(*(dr.gather(mi.Float, logits, i) for i in range(3))))


def _adam_entry(opt: Adam, key: str):
    """(value, promoted, lr, t, m, v, v_max) of ``key``; RuntimeError when Dr.Jit's layout is not the known one."""
    try:
        value, promoted, lr, (t, m, v, v_max) = opt.state[key]
    except (TypeError, ValueError) as exc:
        raise RuntimeError(f"Dr.Jit's Adam state of {key!r} is not (value, promoted, lr, (t, m, v, v_max)) "
                           f"({exc}); radiance.train.optim must follow the installed Dr.Jit") from None
    return value, promoted, lr, t, m, v, v_max


def adam_moments(opt: Adam, key: str) -> Moments:
    """The Adam state of parameter ``key`` as plain numbers."""
    _, _, _, t, m, v, _ = _adam_entry(opt, key)
    return Moments(int(np.asarray(t).reshape(-1)[0]), np.asarray(m), np.asarray(v))


def set_adam_moments(opt: Adam, key: str, moments: Moments) -> None:
    """Replace the Adam state of parameter ``key`` (the value and learning rate stay)."""
    value, promoted, lr, t, m, v, v_max = _adam_entry(opt, key)
    for name, array in (("m", moments.m), ("v", moments.v)):
        if np.asarray(array).size != dr.width(m):
            raise ValueError(f"optimizer state opt.{key}.{name} has the wrong size")
    flat = type(m)  # from numpy arrays, not Python numbers: a literal step count would be baked into kernels
    opt.state[key] = (value, promoted, lr, (type(t)(np.array([moments.t], np.uint32)), flat(moments.m),
                                            flat(moments.v), v_max))


def moment_arrays(opt: Adam) -> dict[str, np.ndarray]:
    """Every parameter's Adam state as checkpoint arrays opt.KEY.t / .m / .v."""
    out = {}
    for key in opt.state:
        mo = adam_moments(opt, key)
        out.update({f"opt.{key}.m": mo.m, f"opt.{key}.v": mo.v, f"opt.{key}.t": np.array([mo.t], np.uint32)})
    return out


def load_moments(opt: Adam, state: dict[str, np.ndarray]) -> None:
    """Adam's state of each of opt's parameters from checkpoint arrays (those absent start afresh);
    ValueError naming an array of the wrong size."""
    for key in list(opt.state):
        if f"opt.{key}.m" in state:
            t = int(np.asarray(state[f"opt.{key}.t"]).reshape(-1)[0])
            set_adam_moments(opt, key, Moments(t, state[f"opt.{key}.m"], state[f"opt.{key}.v"]))
