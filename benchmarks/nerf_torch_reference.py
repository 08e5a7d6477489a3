"""Reference speed of a PyTorch MLP NeRF at the paper's settings, on this machine (for benchmarks/nerf_speed.py).

The same model and work per step as ``radiance --model nerf``: positional encoding (10 frequencies for
position, 4 for direction, input included), 8 x 256 trunk with the input concatenated after layer 4,
density head, 256 bottleneck, 128-wide direction branch; 64 stratified coarse samples, 128 more by
inverse-transform sampling of the coarse weights, the fine network on all 192; MSE on both; Adam.
Rays are random (a training step's cost does not depend on the pixels). Needs only torch and numpy,
which the project does not depend on: run it from a separate environment, for instance

    python3 -m venv /tmp/tv && /tmp/tv/bin/pip install torch numpy   # the CPU wheel
    /tmp/tv/bin/python benchmarks/nerf_torch_reference.py [--steps 3] [--warmup 1] [--batch-rays 1024]

Prints seconds per step and rays/s, plus the float32 sgemm rate (256x256 @ 256x4096) just before, so
the figure can be set against nerf_speed.py's run in the same conditions.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from torch import nn


def encode(x: torch.Tensor, freqs: int) -> torch.Tensor:
    """[x, sin(2^k x), cos(2^k x) for k < freqs] along the last axis."""
    parts = [x]
    for k in range(freqs):
        parts += [torch.sin(2.0**k * x), torch.cos(2.0**k * x)]
    return torch.cat(parts, -1)


class Nerf(nn.Module):
    """The paper's network: returns (raw density (N,), colour logits (N, 3))."""

    def __init__(self, pos_dim=63, dir_dim=27, width=256, layers=8, skip=4):
        super().__init__()
        self.skip = skip
        self.trunk = nn.ModuleList(
            [nn.Linear(pos_dim, width)]
            + [nn.Linear(width + (pos_dim if i == skip + 1 else 0), width) for i in range(1, layers)])
        self.sigma, self.bottleneck = nn.Linear(width, 1), nn.Linear(width, width)
        self.dir_layer, self.rgb = nn.Linear(width + dir_dim, width // 2), nn.Linear(width // 2, 3)

    def forward(self, x, d):
        h = x
        for i, layer in enumerate(self.trunk):
            if i == self.skip + 1:
                h = torch.cat([x, h], -1)
            h = torch.relu(layer(h))
        g = torch.relu(self.dir_layer(torch.cat([self.bottleneck(h), d], -1)))
        return self.sigma(h)[..., 0], self.rgb(g)


def composite(net, o, d, t):
    """Colour (R, 3) and weights (R, S) of rays o + t d through ``net``."""
    pts = o[:, None] + t[..., None] * d[:, None]
    dirs = d[:, None].expand_as(pts)
    raw, rgb = net(encode(pts.reshape(-1, 3), 10), encode(dirs.reshape(-1, 3), 4))
    raw, rgb = raw.reshape(t.shape), torch.sigmoid(rgb.reshape(*t.shape, 3))
    delta = torch.cat([t[:, 1:] - t[:, :-1], torch.full_like(t[:, :1], 1e10)], 1)
    alpha = 1 - torch.exp(-torch.relu(raw) * delta)
    trans = torch.cumprod(torch.cat([torch.ones_like(alpha[:, :1]), 1 - alpha + 1e-10], 1), 1)[:, :-1]
    w = alpha * trans
    return (w[..., None] * rgb).sum(1), w


def sample_pdf(bins, weights, n):
    """n sorted samples per ray from the piecewise-constant pdf of ``weights`` over ``bins``."""
    pdf = (weights + 1e-5) / (weights + 1e-5).sum(-1, keepdim=True)
    cdf = torch.cat([torch.zeros_like(pdf[:, :1]), torch.cumsum(pdf, -1)], -1)
    u = torch.rand(cdf.shape[0], n)
    idx = torch.searchsorted(cdf, u, right=True).clamp(1, cdf.shape[1] - 1)
    lo, hi = torch.gather(cdf, 1, idx - 1), torch.gather(cdf, 1, idx)
    b0, b1 = torch.gather(bins, 1, idx - 1), torch.gather(bins, 1, idx)
    return b0 + (u - lo) / torch.clamp(hi - lo, min=1e-5) * (b1 - b0)


def step(coarse, fine, opt, rays: int, near=2.0, far=6.0):
    """One training step on ``rays`` random rays aimed near the origin."""
    o = torch.nn.functional.normalize(torch.randn(rays, 3), dim=-1) * 4.0
    d = torch.nn.functional.normalize(-o + 0.5 * torch.randn(rays, 3), dim=-1)
    target = torch.rand(rays, 3)
    edges = torch.linspace(near, far, 65)
    t = edges[:-1] + torch.rand(rays, 64) * (edges[1] - edges[0])
    c_rgb, w = composite(coarse, o, d, t)
    mids = 0.5 * (t[:, 1:] + t[:, :-1])
    t_fine = sample_pdf(mids, w[:, 1:-1].detach(), 128).detach()
    t_all, _ = torch.sort(torch.cat([t, t_fine], 1), 1)
    f_rgb, _ = composite(fine, o, d, t_all)
    loss = ((c_rgb - target) ** 2).mean() + ((f_rgb - target) ** 2).mean()
    opt.zero_grad()
    loss.backward()
    opt.step()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=3)
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--batch-rays", type=int, default=1024)
    args = p.parse_args()
    torch.manual_seed(0)
    a, b = torch.rand(256, 256), torch.rand(256, 4096)
    a @ b
    t0 = time.perf_counter()
    for _ in range(20):
        a @ b
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; sgemm 256x256x4096: "
          f"{2 * 256 * 256 * 4096 * 20 / (time.perf_counter() - t0) / 1e9:.0f} GFLOP/s")
    coarse, fine = Nerf(), Nerf()
    opt = torch.optim.Adam(list(coarse.parameters()) + list(fine.parameters()), lr=5e-4)
    times = []
    for i in range(args.warmup + args.steps):
        t0 = time.perf_counter()
        step(coarse, fine, opt, args.batch_rays)
        if i >= args.warmup:
            times.append(time.perf_counter() - t0)
    s = float(np.median(times))
    print(f"PyTorch NeRF, {args.batch_rays} rays x (64 coarse + 192 fine samples): {s:.2f} s/step "
          f"(median of {len(times)}), {args.batch_rays / s:.0f} rays/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
