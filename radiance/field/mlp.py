"""A dense ReLU MLP over per-sample features: BLAS matrix products on the CPU, cooperative vectors on a GPU.

The weights live in one flat Float buffer made by ``drjit.nn.pack`` (the optimizer owns it; checkpoints
store it). On the LLVM backend the buffer is packed row-major and both passes run as numpy (OpenBLAS)
matrix products inside a ``dr.CustomOp``: Dr.Jit's cooperative-vector MLP reaches about an eighth of
BLAS's FLOP rate on these CPUs, and its backward pass dominated a training step (``benchmarks/mlp_speed.py``).
On CUDA the same network runs as Dr.Jit's fused cooperative-vector kernels (tensor cores).
"""

from __future__ import annotations

import drjit as dr
import drjit.nn as nn
import mitsuba as mi
import numpy as np

class MLP:
    """in_dim -> [hidden, ReLU] x layers -> out_dim, no activation on the output.

    ``params`` (the flat weight buffer, a Float) is passed to every call, so the optimizer can own it;
    ``initial`` holds its seeded starting values.
    """

    def __init__(self, in_dim: int, hidden: int, layers: int, out_dim: int, seed: int = 0, blas: bool | None = None):
        self.blas = dr.backend_v(mi.Float) == dr.JitBackend.LLVM if blas is None else blas
        net = nn.Sequential(*[m for _ in range(layers) for m in (nn.Linear(-1, hidden), nn.ReLU())],
                            nn.Linear(-1, out_dim))
        net = net.alloc(mi.TensorXf, in_dim, rng=dr.rng(seed=seed))
        # On LLVM the training layout is row-major (rows of ``stride`` floats), which numpy reads in place.
        self.net = nn.pack(net, layout="training")
        self.initial = self.net["weights"]
        # (weight offset, rows, cols, row stride, bias offset) of each Linear, into the flat buffer
        self.shapes = [(m.weights.offset, *m.weights.shape, m.weights.stride, m.bias.offset)
                       for m in self.net.layers if isinstance(m, nn.Linear)]
        self.workspace = _Workspace()

    def __call__(self, params: mi.Float, inputs: list[mi.Float]) -> list[mi.Float]:
        """Outputs (out_dim Floats of width N) for ``inputs`` (in_dim Floats of width N)."""
        if self.blas:
            needs_grad = [dr.grad_enabled(v) for v in inputs]
            return dr.custom(_BlasMLP, params, list(inputs), self.shapes, needs_grad, self.workspace)
        h = nn.CoopVec(*inputs)
        linears = [m for m in self.net.layers if isinstance(m, nn.Linear)]
        for i, m in enumerate(linears):
            m.weights.buffer = m.bias.buffer = params  # the views read the optimizer's buffer
            h = nn.matvec(m.weights, h, m.bias)
            if i + 1 < len(linears):
                h = dr.maximum(h, 0)
        return list(h)


def _matrices(buf: np.ndarray, shapes):
    """(W (rows, cols), b (rows,)) views of each layer in the flat row-major buffer."""
    return [(buf[w:w + r * s].reshape(r, s)[:, :c], buf[b:b + r]) for w, r, c, s, b in shapes]


class _Workspace:
    """Reused float32 scratch matrices of one MLP: fresh 50 MB numpy arrays every step cost more in page
    faults than the matrix products themselves. ``owner`` is the op whose inputs it holds."""

    def __init__(self):
        self.flat = {}
        self.owner = None

    def get(self, name: str, rows: int, cols: int) -> np.ndarray:
        need = rows * cols
        if self.flat.get(name, np.empty(0)).size < need:
            self.flat[name] = np.empty(int(need * 1.25), dtype=np.float32)
        return self.flat[name][:need].reshape(rows, cols)


CHUNK = 4096  # samples per block: one block's activations stay in the L2 cache


def _aligned(rows: int, cols: int) -> np.ndarray:
    """A fresh (rows, cols) float32 matrix whose rows start on 64-byte boundaries.

    Dr.Jit takes numpy rows without copying and compiles its loads for the pointer's alignment, so rows
    at varying alignments would compile a new variant of the kernels that read them, at random steps.
    Fresh, because Dr.Jit may still read the memory after this call returns."""
    stride = -(-cols // 16) * 16
    raw = np.empty(rows * stride + 16, dtype=np.float32)
    start = (-raw.ctypes.data % 64) // 4
    return raw[start:start + rows * stride].reshape(rows, stride)[:, :cols]


def _read(values: list[mi.Float], out: np.ndarray) -> np.ndarray:
    """Copy Floats into the rows of ``out`` (width-1 values broadcast)."""
    dr.eval(values)  # one kernel for all of them, before numpy reads them one by one
    for row, v in zip(out, values):
        row[:] = np.asarray(v)
    return out


def _forward(layers, x: np.ndarray) -> list[np.ndarray]:
    """Inputs of every layer (post-ReLU for hidden ones) and the output, for one block x (in_dim, n)."""
    acts = [x]
    for i, (w, b) in enumerate(layers):
        h = w @ acts[-1]
        h += b[:, None]
        if i + 1 < len(layers):
            np.maximum(h, 0.0, out=h)
        acts.append(h)
    return acts


class _BlasMLP(dr.CustomOp):
    """The MLP's passes as numpy matrix products on (features, N) matrices, block by block; the
    backward pass recomputes each block's activations (cheaper than storing them)."""

    def eval(self, params, inputs, shapes, needs_grad, workspace):
        self.shapes, self.needs_grad, self.ws = shapes, needs_grad, workspace
        workspace.owner = self
        self.width = n = max(dr.width(v) for v in inputs)
        self.buf = np.array(params)  # a copy: the buffer may change before backward runs
        self.x = _read(inputs, workspace.get("x", len(inputs), n))
        layers = _matrices(self.buf, shapes)
        out = _aligned(shapes[-1][1], n)
        for j in range(0, n, CHUNK):
            out[:, j:j + CHUNK] = _forward(layers, self.x[:, j:j + CHUNK])[-1]
        return [mi.Float(row) for row in out]

    def backward(self):
        if self.ws.owner is not self:
            raise RuntimeError("BLAS MLP: the network ran again before this call's backward pass; "
                               "backpropagate one call at a time, or use one MLP per call")
        n = self.width
        g_out = _read(self.grad_out(), self.ws.get("g", self.shapes[-1][1], n))
        layers = _matrices(self.buf, self.shapes)
        grad = _aligned(1, self.buf.size)[0]
        grad[:] = 0.0
        grad_layers = _matrices(grad, self.shapes)
        rows = [k for k, needed in enumerate(self.needs_grad) if needed]
        gx = _aligned(len(rows), n)
        w_rows = layers[0][0][:, rows].T.copy()
        for j in range(0, n, CHUNK):
            acts = _forward(layers, self.x[:, j:j + CHUNK])
            g = g_out[:, j:j + CHUNK]
            for i in reversed(range(len(layers))):
                gw, gb = grad_layers[i]
                gw += g @ acts[i].T
                gb += g.sum(axis=1)
                if i > 0:
                    g = layers[i][0].T @ g
                    g *= acts[i] > 0
            if rows:
                gx[:, j:j + CHUNK] = w_rows @ g
        grad_inputs = [mi.Float(0.0)] * len(self.needs_grad)
        for k, row in zip(rows, gx):
            grad_inputs[k] = mi.Float(row)
        self.set_grad_in("params", mi.Float(grad))
        self.set_grad_in("inputs", grad_inputs)

    def forward(self):
        raise NotImplementedError("the BLAS MLP has no forward-mode derivative; use reverse mode")

    def name(self):
        return "BlasMLP"
