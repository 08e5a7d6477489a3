"""The NeRF network (trunk with a skip, density head, bottleneck, direction branch) on one flat weight buffer.

Layers, all dense (W (out, in), b (out,)), in buffer order: trunk 0..L-1 (ReLU; layer skip + 1 reads
[x, h]), sigma head (width -> 1), bottleneck (width -> width, linear), direction layer
([bottleneck, d] -> dir_width, ReLU), colour head (dir_width -> 3). Initialisation as PyTorch's nn.Linear
(the reference PyTorch port): W and b uniform in +-1/sqrt(fan_in).

On the LLVM backend both passes are numpy (OpenBLAS) matrix products inside a ``dr.CustomOp`` (field.blas,
as field.mlp, whose measurements apply), in blocks of ``CHUNK`` samples; a training call (weights with
gradients) keeps every block's activations for its backward pass instead of recomputing them (about
10 KB per sample at paper settings). On CUDA the same layers run as cooperative-vector ``matvec``s.
Gradients flow to the weights only (positions and directions are data).
"""

from __future__ import annotations

import drjit as dr
import drjit.nn as nn
import mitsuba as mi
import numpy as np

from radiance.field.blas import (CHUNK, ReverseOnlyOp, Scratch, accumulate, aligned, dense, layer_views,
                                 read_blocks, to_float)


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
        self.scratch = Scratch()  # numpy inputs and kept activations, reused across calls; owner: the newest call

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


class _BlasNerf(ReverseOnlyOp):
    """Forward (and, for training calls, kept activations) and backward as numpy products, block by block."""

    label = "BLAS NeRF network"

    def eval(self, params, inputs, net: NerfNet, keep: bool):
        self.net, n = net, max(dr.width(v) for v in inputs)
        net.scratch.owner = self
        self.n, self.nb = n, (n + CHUNK - 1) // CHUNK
        self.buf = np.array(params)  # a copy: the buffer may change before backward runs
        L, W, P, nb = net.layers, net.width, net.pos_dim, self.nb
        kb = nb if keep else 1  # blocks of activations kept (all for a backward pass, else one reused)
        x = net.scratch.get("x", nb, P + net.dir_dim, CHUNK)
        read_blocks(inputs, x, n)
        acts = [net.scratch.get(f"a{i}", kb, W + (P if i == net.skip else 0), CHUNK) for i in range(L)]
        z = net.scratch.get("z", kb, W + net.dir_dim, CHUNK)
        g = net.scratch.get("g", kb, net.shapes[-1][2], CHUNK)
        out = net.scratch.get("out", nb, 4, CHUNK)
        layers = layer_views(self.buf, net.shapes)
        for j in range(nb):
            s = j if keep else 0
            h = x[j, :P]
            for i in range(L):
                a = acts[i][s]
                inp = acts[net.skip][s] if i == net.skip + 1 else h
                if i == net.skip:  # this layer's output is kept as [x, h]: the next layer's input
                    a[:P] = x[j, :P]
                    a = a[P:]
                dense(*layers[i], inp, a, relu=True)
                h = a
            dense(*layers[L], h, out[j, :1], relu=False)
            dense(*layers[L + 1], h, z[s, :W], relu=False)
            z[s, W:] = x[j, P:]
            dense(*layers[L + 2], z[s], g[s], relu=True)
            dense(*layers[L + 3], g[s], out[j, 1:], relu=False)
        self.keep = keep
        flat = out.transpose(1, 0, 2).reshape(4, -1)
        return [to_float(flat[k, :n]) for k in range(4)]

    def backward(self):
        net, n, nb, L, P, W = self.net, self.n, self.nb, self.net.layers, self.net.pos_dim, self.net.width
        if not self.keep or net.scratch.owner is not self:
            raise RuntimeError("NerfNet backward needs the activations of the network's newest training call")
        g_out = net.scratch.get("gout", nb, 4, CHUNK)
        read_blocks(self.grad_out(), g_out, n)
        layers = layer_views(self.buf, net.shapes)
        grad = aligned(self.buf.size, zero=True)
        grads = layer_views(grad, net.shapes)
        x = net.scratch.get("x", nb, P + net.dir_dim, CHUNK)
        acts = [net.scratch.get(f"a{i}", nb, W + (P if i == net.skip else 0), CHUNK) for i in range(L)]
        z = net.scratch.get("z", nb, W + net.dir_dim, CHUNK)
        g = net.scratch.get("g", nb, net.shapes[-1][2], CHUNK)
        for j in range(nb):
            # Samples whose output gradients are exactly zero (no weight and ReLU-dead density: empty
            # space) add nothing to any weight gradient: keep only the others' columns (exact, not a cut-off).
            live = np.flatnonzero(np.any(g_out[j] != 0, axis=0))
            if live.size == 0:
                continue
            mostly_live = live.size > 0.75 * CHUNK  # the copies would cost more than they save

            def cols(arr):
                return arr if mostly_live else arr[:, live]

            gs, gr = cols(g_out[j, :1]), cols(g_out[j, 1:])
            g_j = cols(g[j])
            accumulate(grads[L + 3], gr, g_j)
            dg = layers[L + 3][0].T @ gr
            dg *= g_j > 0
            accumulate(grads[L + 2], dg, cols(z[j]))
            dfeat = layers[L + 2][0][:, :W].T @ dg
            h = cols(acts[L - 1][j])  # skip < L - 1: the last trunk layer's output is plain
            accumulate(grads[L + 1], dfeat, h)
            accumulate(grads[L], gs, h)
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
                accumulate(grads[i], dh, inp)
                a_prev = inp[P:] if i - 1 == net.skip else inp
                if i > 0:
                    w = layers[i][0][:, P:] if i == net.skip + 1 else layers[i][0]
                    dh = w.T @ dh
        self.set_grad_in("params", mi.Float(grad))  # 64-byte aligned: see field.blas
