"""A fit's records: the running tallies of the epoch in progress, held-out Metrics per epoch, and the run's
metrics.json / metrics.csv (one row per record; extra rows inside an epoch have epoch_fraction < 1)."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from radiance.errors import InputError
from radiance.files import write_text


@dataclass(frozen=True)
class Metrics:
    """Held-out quality after one epoch. psnr in dB; elapsed_s: training time so far (no evaluation);
    samples_per_s: density samples per second; color_samples_per_ray: mean samples decoded by the MLP."""

    epoch: int
    psnr: float
    ssim: float
    loss: float
    elapsed_s: float
    rays_per_s: float
    samples_per_s: float
    grid_res: int
    color_samples_per_ray: float = 0.0
    epoch_fraction: float = 1.0  # < 1: taken inside the epoch (eval_every) or at a budget stop or interrupt


@dataclass(frozen=True)
class FitResult:
    """A finished (or extended) fit: its folder and per-epoch metrics."""

    run_dir: Path
    metrics: tuple[Metrics, ...]


@dataclass
class EpochTally:
    """Running sums of the epoch in progress: rays trained on, density and colour samples, loss x rays,
    and its training seconds. Saved in each checkpoint (as_state), so that a resume can finish a partial
    epoch and measure a record again."""

    rays: int = 0
    samples: int = 0
    colors: int = 0
    loss: float = 0.0
    seconds: float = 0.0

    def add(self, n: int, loss: float, out) -> None:
        """Count a step of n rays with mean loss ``loss`` and RayOutput ``out``."""
        self.rays, self.loss = self.rays + n, self.loss + loss * n
        self.samples, self.colors = self.samples + out.n_density, self.colors + out.n_color

    def as_state(self) -> dict[str, np.ndarray]:
        return {f"tally.{f.name}": np.array(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @staticmethod
    def from_state(state: dict[str, np.ndarray]) -> EpochTally | None:
        """The tally a checkpoint saved, or None for a checkpoint written before tallies were saved."""
        if "tally.rays" not in state:
            return None
        value = {f.name: state[f"tally.{f.name}"] for f in dataclasses.fields(EpochTally)}
        return EpochTally(int(value["rays"]), int(value["samples"]), int(value["colors"]), float(value["loss"]),
                          float(value["seconds"]))


def write_metrics(run_dir: Path, records: list[Metrics]) -> None:
    """metrics.json and metrics.csv of ``records``, each replaced atomically (InputError on a full disk)."""
    rows = [asdict(r) for r in records]
    write_text(Path(run_dir) / "metrics.json", json.dumps(rows, indent=2))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(rows[0]) if rows else ["epoch"])
    writer.writeheader()
    writer.writerows(rows)
    write_text(Path(run_dir) / "metrics.csv", text.getvalue())


def read_metrics(run_dir: Path) -> list[Metrics]:
    """The records of run_dir/metrics.json ([] without one). Keys this version does not know are ignored;
    InputError naming the file when it is not JSON, not a list of records, or a record lacks a number."""
    path = Path(run_dir) / "metrics.json"
    if not path.is_file():
        return []
    fix = "restore it, or delete it to resume without the earlier epochs' records"
    try:
        rows = json.loads(path.read_text())
    except (ValueError, OSError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise InputError(f"{path} is not valid JSON ({type(exc).__name__}); {fix}") from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise InputError(f"{path} is not a list of epoch records; {fix}")
    fields = dataclasses.fields(Metrics)
    required = [f.name for f in fields if f.default is dataclasses.MISSING]
    out = []
    for i, row in enumerate(rows):
        known = {f.name: row[f.name] for f in fields if f.name in row}
        bad = [name for name in required if name not in known]
        bad += [k for k, v in known.items() if isinstance(v, bool) or not isinstance(v, (int, float))]
        if bad:
            raise InputError(f"{path}: record {i + 1} has no number for {', '.join(bad)}; {fix}")
        out.append(Metrics(**known))
    return out
