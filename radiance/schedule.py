"""The default schedules: a fit's epochs sized to its dataset, and ``radiance run`` on photos (a fit that
ends on a laptop, 2 cores, in at most RUN_BUDGET_MINUTES of training) with the plan it prints before fitting.

- Epochs (any fit without --epochs): the whole epochs nearest DEFAULT_TRAINING_RAYS training rays, at least
  1 and at most MAX_DEFAULT_EPOCHS. 100 views at 200x200 (4 M rays) train 2 epochs; 40 at 100x100, 20.
- Resolution: LLFF's coarse scale, the whole-number downscale that brings the photos' longest side nearest
  DEFAULT_LONG_SIDE_PX (4032-pixel phone photos: 8, 504 px; 1280 px video frames: 3, 427 px), or a coarser
  one where an epoch would exceed RUN_EPOCH_RAYS training rays, so that the budget holds several epochs
  on 2 cores (beer's 62 training photos of 711x1265: 8, not 3), unless --res or --downscale says
  otherwise. A downscale of 2, 4 or 8 also lets JPEGs decode at that scale.
- Budget: RUN_BUDGET_MINUTES of training unless --budget says otherwise. The fit stops there, evaluates and
  checkpoints the partial epoch, and the renders and the report are made from that checkpoint.
- Run epochs (unless --epochs is given): the dataset's epochs, or fewer when the budget holds fewer whole
  epochs at the expected rate (at least one): the rate measured for what is fitted (MEASURED_RATES, with
  the sgemm rate of the cores it was measured on) scaled by the sgemm rate these cores measure now
  (radiance.cores). Each epoch's line reports the real one; a slower machine is stopped by the budget.
"""

from __future__ import annotations

import math

# 100 x 200 x 200 rays of `table`: 34.6 dB after two epochs (8 M rays) in 3.8 min on 2 cores, 32.7 after one
DEFAULT_TRAINING_RAYS = 8_000_000
MAX_DEFAULT_EPOCHS = 20  # the course's last milestone epoch; small datasets take it
EPOCHS_RULE = f"the epochs nearest {DEFAULT_TRAINING_RAYS / 1e6:g} M training rays, 1 to {MAX_DEFAULT_EPOCHS}"
DEFAULT_LONG_SIDE_PX = 500  # LLFF trains its forward-facing scenes at 504 x 378 (downscale 8 of 4032 x 3024)
RUN_BUDGET_MINUTES = 20.0
# beer at downscale 8 (0.86 M rays an epoch, 9 by default): 31.12 dB held out after 9 epochs, 10.8 min of
# training on 2 cores (2026-12-18); at its 500-px downscale of 3 an epoch is 6.2 M rays: 9 min at the
# 12k rays/s it ran at (computed, not run)
RUN_EPOCH_RAYS = 1_000_000
# (training rays per second, the cores' sgemm GFLOP/s (radiance.cores) as the fit started) by what is fitted,
# measured on 2 cores over whole fits on 2026-12-18: "grid" a bounded grid (the 200-px table of
# benchmarks/peers.py, its 2 default epochs: 8 M rays in 228.3 s, sgemm 129), "grid+background" a grid with
# its background grid and colour detail grid, as photos are fitted (beer at downscale 8: 9 epochs of 0.86 M
# rays at 88x158 px in 648.4 s, sgemm 106), "nerf" the MLP NeRF at the paper's settings
# (benchmarks/nerf_speed.py: 5.50 s per 1024-ray step, sgemm 102). The cores' speed wanders (sgemm 84-154
# within a day on 2026-12-18): the plan's time is good to tens of percent. A kind not listed is expected to
# be as slow as the slowest listed.
MEASURED_RATES = {"grid": (35.0e3, 129.0), "grid+background": (12.0e3, 106.0), "nerf": (186.0, 102.0)}


def measured_rate(kind: str) -> tuple[float, float]:
    """(training rays/s, sgemm GFLOP/s of the cores then) measured for ``kind`` (a model name, or
    "grid+background"; MEASURED_RATES): a kind not listed gets the slowest."""
    return MEASURED_RATES.get(kind, min(MEASURED_RATES.values()))


def expected_rate(kind: str, gflops: float | None) -> float:
    """Training rays per second expected for ``kind`` on cores whose sgemm runs at ``gflops`` (None: not
    measured, as on the CUDA backend: the rate as measured)."""
    rate, then = measured_rate(kind)
    return rate if gflops is None else rate * gflops / then


def machine_gflops(device: str) -> float | None:
    """The sgemm rate the expected rates scale by: these cores' (radiance.cores) on the CPU backend, None
    on CUDA (whose speed no CPU product tells)."""
    from radiance.cores import sgemm_gflops

    return sgemm_gflops() if device == "cpu" else None


def default_epochs(rays_per_epoch: int) -> int:
    """Whole epochs nearest DEFAULT_TRAINING_RAYS rays in all, within [1, MAX_DEFAULT_EPOCHS]."""
    return min(MAX_DEFAULT_EPOCHS, max(1, round(DEFAULT_TRAINING_RAYS / rays_per_epoch)))


def fit_epochs(requested: int, rays_per_epoch: int) -> int:
    """``requested`` (cfg.fit.epochs), or for 0 the epochs sized to the dataset (default_epochs)."""
    return requested or default_epochs(rays_per_epoch)


def default_downscale(longest_px: int, full_size_rays: int) -> int:
    """The whole-number downscale whose result is nearest DEFAULT_LONG_SIDE_PX along the longest side, or the
    smallest coarser one whose epoch holds at most RUN_EPOCH_RAYS rays (``full_size_rays``: the training
    photos' pixels at full size; a downscale d leaves about full_size_rays / d^2)."""
    nearest = max(1, math.floor(longest_px / DEFAULT_LONG_SIDE_PX + 0.5))
    return max(nearest, math.ceil(math.sqrt(full_size_rays / RUN_EPOCH_RAYS)))


def budget_epochs(rays_per_epoch: int, budget_minutes: float, kind: str, gflops: float | None) -> int:
    """Whole epochs of ``rays_per_epoch`` rays that budget_minutes of training holds at the rate expected for
    ``kind`` on cores of ``gflops`` (expected_rate), at least 1."""
    return max(1, math.floor(budget_minutes * 60 * expected_rate(kind, gflops) / rays_per_epoch))


def plan_text(n_train: int, n_images: int, width: int, height: int, epochs: int, budget_minutes: float,
              kind: str, gflops: float | None) -> str:
    """The line a fit prints before it starts: images (count and training size), rays per epoch, epochs and
    the training time expected for ``kind`` on cores of ``gflops`` (expected_rate), and where a budget (0:
    none) stops it."""
    rays = n_train * width * height
    rate = expected_rate(kind, gflops)
    expected = epochs * rays / rate
    rate_then, gflops_then = measured_rate(kind)
    speed = (f"these cores' sgemm {gflops:.0f} GFLOP/s; {kind} trained at {rate_then / 1e3:.3g}k where it ran at "
             f"{gflops_then:g}" if gflops is not None else f"{kind}, as on 2 CPU cores")
    text = (f"plan: {n_train} training images of {n_images} at {width}x{height} px, {_count(rays)} rays per "
            f"epoch, {epochs} epoch{'s' if epochs != 1 else ''}: {_minutes(expected)} of training at an expected "
            f"{rate / 1e3:.3g}k rays/s ({speed})")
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
