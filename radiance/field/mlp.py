"""A dense ReLU MLP over per-sample features: BLAS matrix products on the CPU, cooperative vectors on a GPU.

The weights live in one flat Float buffer made by ``drjit.nn.pack`` (the optimizer owns it; checkpoints
store it). On the LLVM backend the buffer is packed row-major and both passes run as numpy (OpenBLAS)
matrix products inside a ``dr.CustomOp`` (field.blas): measured on the development CPUs, Dr.Jit's cooperative-vector
MLP reached about an eighth of BLAS's FLOP rate, and its backward pass dominated a training step.
On CUDA the same network runs as Dr.Jit's fused cooperative-vector kernels (tensor cores).
"""

from __future__ import annotations

import drjit as dr
import drjit.nn as nn
import mitsuba as mi
import numpy as np

from radiance.field.blas import (CHUNK, ReverseOnlyOp, Scratch, accumulate, aligned, aligned_rows, dense,
                                 layer_views, read_rows)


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
        self.workspace = Scratch()  # the BLAS passes' inputs and output gradients, reused across calls

    def __call__(self, params: mi.Float, inputs: list[mi.Float]) -> list[mi.Float]:
        """Outputs (out_dim Floats of width N) for ``inputs`` (in_dim Floats of width N)."""
        if self.blas:
            needs_grad = [dr.grad_enabled(v) for v in inputs]
            backward = dr.grad_enabled(params) or any(needs_grad)
            return dr.custom(_BlasMLP, params, list(inputs), self.shapes, needs_grad, backward, self.workspace)
        h = nn.CoopVec(*inputs)
        linears = [m for m in self.net.layers if isinstance(m, nn.Linear)]
        for i, m in enumerate(linears):
            m.weights.buffer = m.bias.buffer = params  # the views read the optimizer's buffer
            h = nn.matvec(m.weights, h, m.bias)
            if i + 1 < len(linears):
                h = dr.maximum(h, 0)
        return list(h)


def _forward(layers, x: np.ndarray) -> list[np.ndarray]:
    """Inputs of every layer (post-ReLU for hidden ones) and the output, for one block x (in_dim, n)."""
    acts = [x]
    for i, (w, b) in enumerate(layers):
        acts.append(dense(w, b, acts[-1], relu=i + 1 < len(layers)))
    return acts


class _BlasMLP(ReverseOnlyOp):
    """The MLP's passes as numpy matrix products on (features, N) matrices, block by block. The forward
    pass keeps the hidden activations (in the workspace) when gradients will be asked for, so the
    backward pass does not recompute them (a quarter of its products)."""

    label = "BLAS MLP"

    def eval(self, params, inputs, shapes, needs_grad, backward, workspace):
        self.shapes, self.needs_grad, self.ws = shapes, needs_grad, workspace
        workspace.owner = self
        self.width = n = max(dr.width(v) for v in inputs)
        self.buf = np.array(params)  # a copy: the buffer may change before backward runs
        self.x = read_rows(inputs, workspace.get("x", len(inputs), n))
        layers = layer_views(self.buf, shapes)
        rows = [shape[1] for shape in shapes[:-1]]
        self.hidden = [workspace.get(f"h{i}", r, n) for i, r in enumerate(rows)] if backward else []
        out = aligned_rows(shapes[-1][1], n)
        for j in range(0, n, CHUNK):
            acts = _forward(layers, self.x[:, j:j + CHUNK])
            for kept, act in zip(self.hidden, acts[1:-1]):
                kept[:, j:j + CHUNK] = act
            out[:, j:j + CHUNK] = acts[-1]
        return [mi.Float(row) for row in out]

    def backward(self):
        if self.ws.owner is not self:
            raise RuntimeError("BLAS MLP: the network ran again before this call's backward pass; "
                               "backpropagate one call at a time, or use one MLP per call")
        n = self.width
        g_out = read_rows(self.grad_out(), self.ws.get("g", self.shapes[-1][1], n))
        layers = layer_views(self.buf, self.shapes)
        grad = aligned(self.buf.size, zero=True)
        grad_layers = layer_views(grad, self.shapes)
        rows = [k for k, needed in enumerate(self.needs_grad) if needed]
        gx = aligned_rows(len(rows), n)
        w_rows = layers[0][0][:, rows].T.copy()
        for j in range(0, n, CHUNK):
            acts = [self.x[:, j:j + CHUNK], *(h[:, j:j + CHUNK] for h in self.hidden)]
            g = g_out[:, j:j + CHUNK]
            for i in reversed(range(len(layers))):
                accumulate(grad_layers[i], g, acts[i])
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
