"""Where a run folder keeps its checkpoints (RUN/ckpt/epoch_NNN.npz) and which is the newest; no Dr.Jit,
so the command line's checks can use it before a backend is chosen."""

from __future__ import annotations

import re
from pathlib import Path


def checkpoint_path(run_dir: Path, epoch: int) -> Path:
    """RUN/ckpt/epoch_NNN.npz of ``epoch`` (1-based)."""
    return Path(run_dir) / "ckpt" / f"epoch_{epoch:03d}.npz"


def latest_epoch(run_dir: Path) -> int:
    """Newest epoch with a checkpoint (ckpt/epoch_NNN.npz) in run_dir, 0 when none."""
    found = [int(m.group(1)) for p in (Path(run_dir) / "ckpt").glob("epoch_*.npz")
             if (m := re.fullmatch(r"epoch_(\d+)\.npz", p.name))]
    return max(found, default=0)
