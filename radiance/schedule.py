"""The default schedule of ``radiance run`` on photos: a fit that ends on a laptop (2 cores) in at most
RUN_BUDGET_MINUTES of training, and the plan it prints before fitting.

- Resolution: LLFF's coarse scale, the whole-number downscale that brings the photos' longest side nearest
  DEFAULT_LONG_SIDE_PX (4032-pixel phone photos: 8, 504 px; 1280 px video frames: 3, 427 px), unless
  --res or --downscale says otherwise. A downscale of 2, 4 or 8 also lets JPEGs decode at that scale.
- Budget: RUN_BUDGET_MINUTES of training unless --budget says otherwise. The fit stops there, evaluates and
  checkpoints the partial epoch, and the renders and the report are made from that checkpoint.
- Epochs (unless --epochs is given): as many whole epochs as the budget holds at ASSUMED_RAYS_PER_S, at
  least one. The rate is assumed, not measured: each epoch's line reports the real one; a slower machine
  is stopped by the budget, a faster one finishes early.
"""

from __future__ import annotations

import math

DEFAULT_LONG_SIDE_PX = 500  # LLFF trains its forward-facing scenes at 504 x 378 (downscale 8 of 4032 x 3024)
RUN_BUDGET_MINUTES = 20.0
# Training rays per second on 2 cores. grid: the beer capture at downscale 8 trained 10 epochs of 62 x
# 90 x 160 rays in 33 min (4.5k rays/s; the 200-pixel table ran at 7-8.7k); nerf: 94 rays/s at the paper's
# settings. Both rounded down; a model not listed is assumed to be as slow as the slowest listed.
ASSUMED_RAYS_PER_S = {"grid": 4000.0, "nerf": 90.0}


def assumed_rate(model: str) -> float:
    """Training rays per second assumed for ``model`` (ASSUMED_RAYS_PER_S)."""
    return ASSUMED_RAYS_PER_S.get(model, min(ASSUMED_RAYS_PER_S.values()))


def default_downscale(longest_px: int) -> int:
    """The whole-number downscale whose result is nearest DEFAULT_LONG_SIDE_PX along the longest side."""
    return max(1, math.floor(longest_px / DEFAULT_LONG_SIDE_PX + 0.5))


def budget_epochs(rays_per_epoch: int, budget_minutes: float, model: str) -> int:
    """Whole epochs of ``rays_per_epoch`` rays that budget_minutes of training holds at the model's
    assumed rate (assumed_rate), at least 1."""
    return max(1, math.floor(budget_minutes * 60 * assumed_rate(model) / rays_per_epoch))


def plan_text(n_train: int, n_images: int, width: int, height: int, epochs: int, budget_minutes: float,
              model: str) -> str:
    """The line a fit prints before it starts: images (count and training size), rays per epoch, epochs and
    the training time expected at the model's assumed rate, and where a budget (0: none) stops it."""
    rays = n_train * width * height
    rate = assumed_rate(model)
    expected = epochs * rays / rate
    text = (f"plan: {n_train} training images of {n_images} at {width}x{height} px, {_count(rays)} rays per "
            f"epoch, {epochs} epoch{'s' if epochs != 1 else ''}: {_minutes(expected)} of training at an assumed "
            f"{rate / 1e3:.3g}k rays/s ({model})")
    if budget_minutes > 0 and expected > budget_minutes * 60:
        reach = budget_minutes * 60 * rate / rays
        text += f"; the {budget_minutes:g}-minute budget stops it first, at about {reach:.2g} epochs"
    elif budget_minutes > 0:
        text += f", within the {budget_minutes:g}-minute budget"
    return text


def _count(n: int) -> str:
    return f"{n / 1e6:.2f} M" if n >= 100_000 else f"{n:,}"


def _minutes(seconds: float) -> str:
    return f"about {seconds:.0f} s" if seconds < 90 else f"about {seconds / 60:.0f} min"
