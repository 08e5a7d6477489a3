"""How fast this machine's CPU cores are now: numpy's sgemm rate (262144x64 @ 64x64, the figure every
benchmark prints beside its own), by which radiance.schedule scales the training rates it measured."""

from __future__ import annotations

import functools
import time

import numpy as np

SGEMM_ROWS, SGEMM_COLS = 262144, 64
SGEMM_TRIES = 6  # the best of six products (about 0.2 s in all on 2 cores): the least disturbed by other work


@functools.cache
def sgemm_gflops() -> float:
    """GFLOP/s of numpy's float32 matrix product (262144x64) @ (64x64) on these cores, the best of
    SGEMM_TRIES (measured once a process)."""
    a = np.full((SGEMM_ROWS, SGEMM_COLS), 0.5, np.float32)
    b = np.full((SGEMM_COLS, SGEMM_COLS), 0.25, np.float32)
    out = np.empty_like(a)
    best = np.inf
    for _ in range(SGEMM_TRIES):
        start = time.perf_counter()
        np.matmul(a, b, out=out)
        best = min(best, time.perf_counter() - start)
    return 2.0 * SGEMM_ROWS * SGEMM_COLS * SGEMM_COLS / best / 1e9
