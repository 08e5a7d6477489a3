"""The NeRF network (trunk with a skip, density head, bottleneck, direction branch) on one flat weight buffer.

Layers, all dense (W (out, in), b (out,)), in buffer order: trunk 0..L-1 (ReLU; layer skip + 1 reads
[x, h]), sigma head (width -> 1), bottleneck (width -> width, linear), direction layer
([bottleneck, d] -> dir_width, ReLU), colour head (dir_width -> 3). Initialisation as PyTorch's nn.Linear
(the reference PyTorch port): W and b uniform in +-1/sqrt(fan_in).

On the LLVM backend both passes are numpy (OpenBLAS) matrix products inside a ``dr.CustomOp`` (as
``radiance.mlp``, whose measurements apply), in blocks of ``CHUNK`` samples; a training call (weights with
gradients) keeps every block's activations for its backward pass instead of recomputing them (about
10 KB per sample at paper settings). On CUDA the same layers run as cooperative-vector ``matvec``s.
Gradients flow to the weights only (positions and directions are data).
"""

from __future__ import annotations

import drjit as dr
import drjit.nn as nn
import mitsuba as mi
import numpy as np

CHUNK = 4096  # samples per block


class NerfNet:
    """(encoded position (pos_dim Floats), encoded direction (dir_dim Floats)) -> (raw density Float,
    colour logits Array3f), all of width N. ``initial`` is the seeded flat weight buffer (Float)."""

    def __init__(self, pos_dim: int, dir_dim: int, layers: int, width: int, skip: int, dir_width: int,
                 seed: int = 0, blas: bool | None = None):
        if not 0 <= skip < layers - 1:
            raise ValueError(f"a NeRF trunk of {layers} layers cannot concatenate its input after layer {skip} "
                             "(needs 0 <= skip < layers - 1)")
        self.blas = dr.backend_v(mi.Float) == dr.JitBackend.LLVM if blas is None else blas
        self.pos_dim, self.dir_dim, self.layers, self.width, self.skip = pos_dim, dir_dim, layers, width, skip
        dims = [(width, pos_dim)] + [(width, width + (pos_dim if i == skip + 1 else 0)) for i in range(1, layers)]
        dims += [(1, width), (width, width), (dir_width, width + dir_dim), (3, dir_width)]
        rng = np.random.default_rng(seed)
        tensors = []
        for rows, cols in dims:
            bound = 1.0 / np.sqrt(cols)
            tensors += [mi.TensorXf(rng.uniform(-bound, bound, (rows, cols)).astype(np.float32)),
                        mi.TensorXf(rng.uniform(-bound, bound, rows).astype(np.float32))]
        views = nn.pack(*tensors, layout="training")
        self.views = list(zip(views[0::2], views[1::2]))
        self.initial = views[0].buffer
        # (weight offset, rows, cols, row stride, bias offset) of each layer, into the flat buffer
        self.shapes = [(w.offset, *w.shape, w.stride, b.offset) for w, b in self.views]
        self.store = {}  # numpy scratch and kept activations, reused across calls (page faults cost)
        self.pending = 0  # calls made; a backward must belong to the newest one

    @property
    def flops_per_sample(self) -> int:
        """Multiply-adds x 2 of one forward pass per sample."""
        return 2 * sum(r * c for _, r, c, _, _ in self.shapes)

    def __call__(self, params: mi.Float, pos: list[mi.Float], dirs: list[mi.Float]) -> tuple[mi.Float, mi.Array3f]:
        if self.blas:
            out = dr.custom(_BlasNerf, params, list(pos) + list(dirs), self, dr.grad_enabled(params))
            return out[0], mi.Array3f(out[1], out[2], out[3])
        return self._coop(params, pos, dirs)

    def _coop(self, params, pos, dirs):
        """The cooperative-vector network (CUDA, or any backend when blas=False)."""
        for w, b in self.views:
            w.buffer = b.buffer = params  # the views read the optimizer's buffer
        trunk, (ws, bs), (wb, bb), (wd, bd), (wr, br) = self.views[:self.layers], *self.views[self.layers:]
        h = nn.CoopVec(*pos)
        for i, (w, b) in enumerate(trunk):
            if i == self.skip + 1:
                h = nn.CoopVec(*pos, *list(h))
            h = dr.maximum(nn.matvec(w, h, b), 0)
        raw = list(nn.matvec(ws, h, bs))[0]
        g = dr.maximum(nn.matvec(wd, nn.CoopVec(*list(nn.matvec(wb, h, bb)), *dirs), bd), 0)
        rgb = list(nn.matvec(wr, g, br))
        return mi.Float(raw), mi.Array3f(rgb[0], rgb[1], rgb[2])

    def scratch(self, name: str, *shape: int) -> np.ndarray:
        """A reused float32 array of ``shape`` (contents undefined)."""
        need = int(np.prod(shape))
        if self.store.get(name, np.empty(0)).size < need:
            self.store[name] = np.empty(int(need * 1.25), dtype=np.float32)
        return self.store[name][:need].reshape(shape)


def _aligned(n: int) -> np.ndarray:
    """A fresh float32 array of n zeros at a 64-byte boundary. Dr.Jit wraps numpy memory as it is and
    compiles a kernel per alignment it sees, so alignment that varies from step to step recompiles."""
    raw = np.zeros(n + 16, dtype=np.float32)
    start = (-raw.ctypes.data % 64) // 4
    return raw[start:start + n]


def _to_float(values: np.ndarray) -> mi.Float:
    out = _aligned(values.size)
    out[:] = values
    return mi.Float(out)


def _layers(buf: np.ndarray, shapes):
    """(W (rows, cols), b (rows,)) views of each layer in the flat row-major buffer."""
    return [(buf[w:w + r * s].reshape(r, s)[:, :c], buf[b:b + r]) for w, r, c, s, b in shapes]


def _blocks(values: list[mi.Float], out: np.ndarray, n: int) -> None:
    """Copy Floats of width n into rows of ``out`` (blocks, rows, CHUNK); columns past n become 0."""
    dr.eval(values)  # one kernel for all of them
    flat = np.zeros(out.shape[0] * out.shape[2], dtype=np.float32)
    for row, v in enumerate(values):
        flat[:n] = np.asarray(v)
        out[:, row, :] = flat.reshape(out.shape[0], out.shape[2])


def _dense(w, b, x, out, relu: bool):
    """out = act(w @ x + b) in place, for one block."""
    np.matmul(w, x, out=out)
    out += b[:, None]
    if relu:
        np.maximum(out, 0.0, out=out)
    return out


class _BlasNerf(dr.CustomOp):
    """Forward (and, for training calls, kept activations) and backward as numpy products, block by block."""

    def eval(self, params, inputs, net: NerfNet, keep: bool):
        self.net, n = net, max(dr.width(v) for v in inputs)
        net.pending += 1
        self.call, self.n, self.nb = net.pending, n, (n + CHUNK - 1) // CHUNK
        self.buf = np.array(params)  # a copy: the buffer may change before backward runs
        L, W, P, nb = net.layers, net.width, net.pos_dim, self.nb
        kb = nb if keep else 1  # blocks of activations kept (all for a backward pass, else one reused)
        x = net.scratch("x", nb, P + net.dir_dim, CHUNK)
        _blocks(inputs, x, n)
        acts = [net.scratch(f"a{i}", kb, W + (P if i == net.skip else 0), CHUNK) for i in range(L)]
        z = net.scratch("z", kb, W + net.dir_dim, CHUNK)
        g = net.scratch("g", kb, net.shapes[-1][2], CHUNK)
        out = net.scratch("out", nb, 4, CHUNK)
        layers = _layers(self.buf, net.shapes)
        for j in range(nb):
            s = j if keep else 0
            h = x[j, :P]
            for i in range(L):
                a = acts[i][s]
                inp = acts[net.skip][s] if i == net.skip + 1 else h
                if i == net.skip:  # this layer's output is kept as [x, h]: the next layer's input
                    a[:P] = x[j, :P]
                    a = a[P:]
                _dense(*layers[i], inp, a, relu=True)
                h = a
            _dense(*layers[L], h, out[j, :1], relu=False)
            _dense(*layers[L + 1], h, z[s, :W], relu=False)
            z[s, W:] = x[j, P:]
            _dense(*layers[L + 2], z[s], g[s], relu=True)
            _dense(*layers[L + 3], g[s], out[j, 1:], relu=False)
        self.keep = keep
        flat = out.transpose(1, 0, 2).reshape(4, -1)
        return [_to_float(flat[k, :n]) for k in range(4)]

    def backward(self):
        net, n, nb, L, P, W = self.net, self.n, self.nb, self.net.layers, self.net.pos_dim, self.net.width
        if not self.keep or self.call != net.pending:
            raise RuntimeError("NerfNet backward needs the activations of the network's newest training call")
        g_out = net.scratch("gout", nb, 4, CHUNK)
        _blocks(self.grad_out(), g_out, n)
        layers = _layers(self.buf, net.shapes)
        grad = _aligned(self.buf.size)
        grads = _layers(grad, net.shapes)
        x = net.scratch("x", nb, P + net.dir_dim, CHUNK)
        acts = [net.scratch(f"a{i}", nb, W + (P if i == net.skip else 0), CHUNK) for i in range(L)]
        z = net.scratch("z", nb, W + net.dir_dim, CHUNK)
        g = net.scratch("g", nb, net.shapes[-1][2], CHUNK)

        def accumulate(i, dy, inp):
            gw, gb = grads[i]
            gw += dy @ inp.T
            gb += dy.sum(axis=1)

        for j in range(nb):
            # Samples whose output gradients are exactly zero (no weight and ReLU-dead density: empty
            # space) add nothing to any weight gradient: keep only the others' columns (exact, not a cut-off).
            live = np.flatnonzero(np.any(g_out[j] != 0, axis=0))
            if live.size == 0:
                continue
            dense = live.size > 0.75 * CHUNK  # mostly live: the copies would cost more than they save

            def cols(arr):
                return arr if dense else arr[:, live]

            gs, gr = cols(g_out[j, :1]), cols(g_out[j, 1:])
            g_j = cols(g[j])
            accumulate(L + 3, gr, g_j)
            dg = layers[L + 3][0].T @ gr
            dg *= g_j > 0
            accumulate(L + 2, dg, cols(z[j]))
            dfeat = layers[L + 2][0][:, :W].T @ dg
            h = cols(acts[L - 1][j])  # skip < L - 1: the last trunk layer's output is plain
            accumulate(L + 1, dfeat, h)
            accumulate(L, gs, h)
            dh = layers[L + 1][0].T @ dfeat
            dh += layers[L][0].T @ gs
            a_prev = h
            for i in reversed(range(L)):
                a = a_prev
                if i == 0:
                    inp = cols(x[j, :P])
                elif i == net.skip + 1:
                    inp = cols(acts[net.skip][j])
                else:
                    inp = cols(acts[i - 1][j])
                dh *= a > 0
                accumulate(i, dh, inp)
                a_prev = inp[P:] if i - 1 == net.skip else inp
                if i > 0:
                    w = layers[i][0][:, P:] if i == net.skip + 1 else layers[i][0]
                    dh = w.T @ dh
        self.set_grad_in("params", mi.Float(grad))  # 64-byte aligned: see _aligned

    def forward(self):
        raise NotImplementedError("the BLAS NeRF network has no forward-mode derivative; use reverse mode")

    def name(self):
        return "BlasNerf"
