"""Epoch arithmetic on metrics.json's records: which epochs the table lists, progress, seconds per epoch."""

from __future__ import annotations

import numpy as np


def milestone_epochs(epochs: list[int]) -> list[int]:
    """Epochs the table lists: every epoch of a run of at most 10, else every 5th and the last."""
    if len(epochs) <= 10:
        return list(epochs)
    return [e for e in epochs if e % 5 == 0 or e == epochs[-1]]


def progress(record: dict) -> float:
    """Epochs trained when a metrics.json record was taken: epoch - 1 + epoch_fraction."""
    return record["epoch"] - 1 + float(record.get("epoch_fraction", 1.0))


def epoch_seconds(records: list[dict]) -> list[float]:
    """Training seconds of each epoch: differences of metrics.json's cumulative elapsed_s."""
    elapsed = [float(r.get("elapsed_s", np.nan)) for r in records]
    return [b - a for a, b in zip([0.0] + elapsed[:-1], elapsed)]


def table_records(records: list[dict]) -> list[tuple[str, dict, float]]:
    """(epoch label, record, training seconds since the previous row) for the epoch table: whole epochs at
    milestone_epochs, and a last record taken inside an epoch (a budget stop) as e.g. '2.4'."""
    whole = [r for r in records if r.get("epoch_fraction", 1.0) >= 1]
    seconds = dict(zip([r["epoch"] for r in whole], epoch_seconds(whole)))
    by_epoch = {r["epoch"]: r for r in whole}
    rows = [(str(e), by_epoch[e], seconds[e]) for e in milestone_epochs(list(by_epoch))]
    last = records[-1]
    if last.get("epoch_fraction", 1.0) < 1:
        before = whole[-1].get("elapsed_s", 0.0) if whole else 0.0
        rows.append((f"{progress(last):.3g}", last, last.get("elapsed_s", np.nan) - before))
    return rows
