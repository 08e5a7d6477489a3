"""The optimizer: Adam over a model's parameters and the trainer's own (learned background, per-photo
exposure), its learning rates, the background colour it holds, and the one adapter that reads and writes
Adam's moments.

A model's grids (Model.sparse_keys) are updated sparsely (SparseAdam): a training render records the
cells it looked up (field.cells.TouchedCells, ``opt.touched``), and each step updates the values and
moments of those cells alone, in place, with the step's bias correction (as a lazy Adam does). Cells no
batch touches keep their values and moments; the dense Adam would only have decayed their momentum.

Dr.Jit keeps each parameter's Adam state in a private tuple, ``opt.state[key] = (value, promoted, lr,
(t, m, v, v_max))``: t the UInt32 step count, m and v the first and second moment estimates (flat arrays
of the parameter's size), v_max AMSGrad's (None here). SparseAdam's grids keep that tuple with the two
moments in one array, (t, mv, None, None): per packet of a grid row (field.cells.packet: 4 channels, or
1), its m then its v, so that an update at a random row reads and writes one cache line, not two.
adam_moments / set_adam_moments are the only code that knows these layouts; tests/train/test_optim.py
pins them, so a Dr.Jit upgrade that changes Adam's fails there.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np
from drjit.opt import Adam

from radiance.field.cells import TouchedCells, owned, packet
from radiance.field.volume import sigmoid
from radiance.train.model import Model, decay_scale

EXTRA_KEYS = ("background", "exposure")  # optimised beside the field, saved as plain arrays


@dataclass(frozen=True)
class Moments:
    """Adam's state of one parameter: t (steps taken), m and v: float32 first and second moments, (size,)
    or, read from SparseAdam's interleaved array, (size / packet, packet) views of it (no copy: a
    checkpoint writes them in chunks)."""

    t: int
    m: np.ndarray
    v: np.ndarray


class SparseAdam(Adam):
    """Dr.Jit's Adam, except for the parameters named in ``sparse``: those are held without gradients, and a
    step updates only the entries the step's lookups recorded in ``touched``. Their moments are interleaved
    (the module docstring): state (value, promoted, lr, (t, mv, None, None))."""

    def __init__(self, lr: float, sparse: tuple[str, ...] = ()):
        self.sparse = frozenset(sparse)
        self.touched = TouchedCells()
        super().__init__(lr=lr)

    def __setitem__(self, key: str, value) -> None:
        super().__setitem__(key, value)
        if key in self.sparse:  # held detached (the render differentiates gathered copies: touched) and
            # in memory of its own, as the steps write into it (an array from numpy may share numpy's)
            entry = self.state[key]
            self.state[key] = (type(entry[0])(owned(dr.detach(entry[0]).array), entry[0].shape), *entry[1:])

    def _reset(self, key: str, value, promoted: bool) -> None:
        if key not in self.sparse:
            super()._reset(key, value, promoted)
            return
        mv = dr.opaque(mi.Float, 0, 2 * dr.width(value.array))
        self.state[key] = (value, promoted, None, (mi.UInt32(0), mv, None, None))

    def step(self, **kwargs) -> None:
        """Adam's step on the dense parameters, then the sparse update of the touched entries; one eval."""
        held = {key: self.state.pop(key) for key in self.sparse if key in self.state}
        try:
            super().step(eval=False)
        finally:
            self.state.update(held)
        for key in held:
            self._sparse_step(key)
        self.touched.by_key.clear()
        dr.eval()

    def _sparse_step(self, key: str) -> None:
        value, promoted, lr, (t, mv, _, _) = self.state[key]
        t = t + 1
        dr.make_opaque(t)  # Adam starts it as a literal: its bias correction would be baked into a new kernel each step
        self.state[key] = (value, promoted, lr, (t, mv, None, None))
        touched = self.touched.by_key.get(key)
        if touched is None:  # the batch missed this grid
            return
        kind, per_cell = packet(touched.channels)
        rows = dr.arange(mi.UInt32, dr.width(touched.values) * per_cell // touched.channels)  # a packet each
        active = rows < dr.opaque(mi.UInt32, touched.count * per_cell)
        at = dr.gather(mi.UInt32, touched.cells, rows // per_cell, active) * per_cell + rows % per_cell
        grad = dr.gather(kind, dr.grad(touched.values), rows, active)
        width = 4 if kind is mi.Vector4f else 1
        pair = dr.gather(mi.ArrayXf, mv, at, active, shape=(2 * width, dr.width(rows)))  # one packet: m, v
        m_old, v_old = (kind(*pair[:width]), kind(*pair[width:])) if width > 1 else (pair[0], pair[1])
        m_new = dr.lerp(grad, m_old, self.beta_1)
        v_new = dr.lerp(dr.square(grad), v_old, self.beta_2)
        # evaluated before the scatters: a scatter into an array that a pending read still holds copies it.
        # Only the moments: ``at`` and the new values are recomputed in the scatters' kernel, cheaper than
        # writing them out and reading them back (13 arrays of the touched rows, now 8)
        dr.eval(m_new, v_new)
        del pair, m_old, v_old  # pending reads of mv: the scatter below would copy it
        tf = mi.Float64(t)
        debias = dr.sqrt(1 - dr.power(mi.Float64(self.beta_2), tf)) / (1 - dr.power(mi.Float64(self.beta_1), tf))
        rate = dr.opaque(mi.Float, self.lr if lr is None else lr)  # changes every step: never a literal
        scale = -mi.Float(debias) * rate
        dr.make_opaque(scale)  # one value, computed once rather than in every lane
        x_new = dr.fma(m_new * dr.rsqrt(v_new + self.epsilon ** 2), scale,
                       dr.gather(kind, dr.detach(touched.values), rows, active))
        moments = [*m_new, *v_new] if width > 1 else [m_new, v_new]
        dr.scatter(mv, mi.ArrayXf(*moments), at, active)  # one scatter: two into one array split the kernel
        dr.scatter(value.array, x_new, at, active)


def make_optimizer(model: Model, params: dict, background, n_photos: int = 0) -> Adam:
    """Adam over the field's parameters (its grids, Model.sparse_keys, updated sparsely: SparseAdam), plus
    the learned background colour and, with cfg.fit.exposure, a log-scale and offset (3 + 3 floats) per
    training photo (n_photos)."""
    sparse = tuple(key for key in getattr(model, "sparse_keys", ()) if key in params)
    opt = SparseAdam(lr=model.cfg.fit.lr_mlp, sparse=sparse)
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


def _packet_width(value) -> int:
    """Floats per packet of an interleaved-moment grid's rows (field.cells.packet)."""
    kind, _ = packet(value.shape[-1])
    return 4 if kind is mi.Vector4f else 1


def adam_moments(opt: Adam, key: str) -> Moments:
    """The Adam state of parameter ``key`` as plain numbers."""
    value, _, _, t, m, v, _ = _adam_entry(opt, key)
    step = int(np.asarray(t).reshape(-1)[0])
    if v is None:  # SparseAdam's interleaved moments
        pairs = np.asarray(m).reshape(-1, 2, _packet_width(value))
        return Moments(step, pairs[:, 0], pairs[:, 1])
    return Moments(step, np.asarray(m), np.asarray(v))


def set_adam_moments(opt: Adam, key: str, moments: Moments) -> None:
    """Replace the Adam state of parameter ``key`` (the value and learning rate stay)."""
    value, promoted, lr, t, m, v, v_max = _adam_entry(opt, key)
    size = dr.width(value.array) if dr.is_tensor_v(value) else dr.width(value)
    for name, array in (("m", moments.m), ("v", moments.v)):
        if np.asarray(array).size != size:
            raise ValueError(f"optimizer state opt.{key}.{name} has the wrong size")
    flat = type(m)  # from numpy arrays, not Python numbers: a literal step count would be baked into kernels
    step = type(t)(np.array([moments.t], np.uint32))
    if v is None:  # SparseAdam's interleaved moments
        width = _packet_width(value)
        pairs = np.stack([np.asarray(a, np.float32).reshape(-1, width) for a in (moments.m, moments.v)], axis=1)
        opt.state[key] = (value, promoted, lr, (step, owned(flat(pairs.ravel())), None, v_max))
        return
    opt.state[key] = (value, promoted, lr, (step, owned(flat(moments.m)), owned(flat(moments.v)), v_max))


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
