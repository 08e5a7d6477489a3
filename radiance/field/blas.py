"""numpy (OpenBLAS) pieces shared by the networks that run their passes as matrix products inside a
``dr.CustomOp`` on the LLVM backend (field.mlp.MLP, field.nerf_net.NerfNet).

Weights live in one flat float32 buffer packed row-major by ``drjit.nn.pack`` (layout "training"); a
layer is described by ``(weight offset, rows, cols, row stride, bias offset)`` into it. Activations are
(features, samples) matrices, processed ``CHUNK`` samples at a time.

Two costs shape these helpers. Dr.Jit wraps numpy memory handed to ``mi.Float`` as it is, without a copy,
and compiles its loads for the pointer's alignment: rows at varying alignments would compile a new variant
of the kernels that read them, at random steps, so every array given back to Dr.Jit starts on a 64-byte
boundary and is fresh (Dr.Jit may still read it after the op returns). And fresh 50 MB numpy arrays every
step cost more in page faults than the matrix products themselves, so scratch arrays are reused.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

CHUNK = 4096  # samples per block: one block's activations stay in the L2 cache
ALIGN_FLOATS = 16  # 64 bytes of float32


def aligned(n: int, zero: bool = False) -> np.ndarray:
    """A fresh float32 array of n values (zeros when ``zero``, else undefined) at a 64-byte boundary."""
    raw = (np.zeros if zero else np.empty)(n + ALIGN_FLOATS, dtype=np.float32)
    start = (-raw.ctypes.data % 64) // 4
    return raw[start:start + n]


def aligned_rows(rows: int, cols: int) -> np.ndarray:
    """A fresh (rows, cols) float32 matrix (contents undefined) whose rows all start on 64-byte boundaries."""
    stride = -(-cols // ALIGN_FLOATS) * ALIGN_FLOATS
    return aligned(rows * stride).reshape(rows, stride)[:, :cols]


def to_float(values: np.ndarray) -> mi.Float:
    """A Float holding a copy of the 1-D float32 ``values`` (in fresh aligned memory)."""
    out = aligned(values.size)
    out[:] = values
    return mi.Float(out)


class Scratch:
    """Reused float32 arrays by name, grown (by a quarter more than asked) when a call needs more.

    ``owner``: the op whose inputs or activations the arrays hold now (set by each call); a backward pass
    checks it is still its own before reading them.
    """

    def __init__(self):
        self.flat: dict[str, np.ndarray] = {}
        self.owner = None

    def get(self, name: str, *shape: int) -> np.ndarray:
        """The array ``name`` viewed as ``shape`` (contents undefined: left over from earlier calls)."""
        need = int(np.prod(shape))
        if self.flat.get(name, np.empty(0)).size < need:
            self.flat[name] = np.empty(int(need * 1.25), dtype=np.float32)
        return self.flat[name][:need].reshape(shape)


def layer_views(buf: np.ndarray, shapes) -> list[tuple[np.ndarray, np.ndarray]]:
    """(W (rows, cols), b (rows,)) views of each layer of ``shapes`` in the flat row-major buffer ``buf``."""
    return [(buf[w:w + r * s].reshape(r, s)[:, :c], buf[b:b + r]) for w, r, c, s, b in shapes]


def read_rows(values: list[mi.Float], out: np.ndarray) -> np.ndarray:
    """Copy Floats of width N into the rows of ``out`` (len(values), N) (width-1 values broadcast)."""
    dr.eval(values)  # one kernel for all of them, before numpy reads them one by one
    for row, v in zip(out, values):
        row[:] = np.asarray(v)
    return out


def read_blocks(values: list[mi.Float], out: np.ndarray, n: int) -> None:
    """Copy Floats of width n into rows of ``out`` (blocks, len(values), CHUNK); columns past n become 0."""
    dr.eval(values)  # one kernel for all of them
    flat = np.zeros(out.shape[0] * out.shape[2], dtype=np.float32)
    for row, v in enumerate(values):
        flat[:n] = np.asarray(v)
        out[:, row, :] = flat.reshape(out.shape[0], out.shape[2])


def dense(w: np.ndarray, b: np.ndarray, x: np.ndarray, out: np.ndarray | None = None, relu: bool = True) -> np.ndarray:
    """act(w @ x + b) for one block x (cols, n): into ``out`` (rows, n) when given, else a new array."""
    out = np.matmul(w, x, out=out)
    out += b[:, None]
    if relu:
        np.maximum(out, 0.0, out=out)
    return out


def accumulate(grad_layer: tuple[np.ndarray, np.ndarray], dy: np.ndarray, x: np.ndarray) -> None:
    """Add one block's weight and bias gradients, dy @ x.T and dy summed over samples, to ``grad_layer``
    ((rows, cols), (rows,) views of the gradient buffer); dy (rows, n), x (cols, n): the layer's input."""
    gw, gb = grad_layer
    gw += dy @ x.T
    gb += dy.sum(axis=1)


class ReverseOnlyOp(dr.CustomOp):
    """A ``dr.CustomOp`` with a reverse-mode pass only; ``label`` names it in the forward-mode error."""

    label = "BLAS network"

    def forward(self):
        raise NotImplementedError(f"the {self.label} has no forward-mode derivative; use reverse mode")

    def name(self):
        return type(self).__name__.lstrip("_")
