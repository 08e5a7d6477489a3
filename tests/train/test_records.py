"""metrics.json / metrics.csv: round trip, and one-line refusals of files that are not a run's records."""

from __future__ import annotations

import json

import numpy as np
import pytest

from radiance.errors import InputError
from radiance.train.records import EpochTally, Metrics, read_metrics, write_metrics

RECORDS = [Metrics(1, 15.5, 0.4, 0.04, 12.5, 600.0, 9000.0, 16, 3.5),
           Metrics(2, 17.25, 0.5, 0.02, 20.0, 1200.0, 18000.0, 16, 4.0, epoch_fraction=0.5)]


def test_records_round_trip_and_csv_has_a_header(tmp_path):
    write_metrics(tmp_path, RECORDS)
    assert read_metrics(tmp_path) == RECORDS
    lines = (tmp_path / "metrics.csv").read_text().splitlines()
    assert lines[0].startswith("epoch,psnr,ssim,loss,elapsed_s") and len(lines) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.csv", "metrics.json"]  # no temporary files
    assert read_metrics(tmp_path / "elsewhere") == []


def test_unknown_keys_are_ignored(tmp_path):
    rows = json.loads(json.dumps([dict(vars(r)) for r in RECORDS]))
    rows[0]["gpu_memory_gib"] = 3.0  # a later version's extra figure
    (tmp_path / "metrics.json").write_text(json.dumps(rows))
    assert read_metrics(tmp_path) == RECORDS


@pytest.mark.parametrize("text, why", [("{not json", "not valid JSON"), ("[1, 2]", "not a list of epoch records"),
                                        ('{"epoch": 1}', "not a list of epoch records"),
                                        ('[{"epoch": 1, "psnr": 20.0}]', "no number for ssim"),
                                        ('[{"epoch": 1, "psnr": "high", "ssim": 0, "loss": 0, "elapsed_s": 0, '
                                         '"rays_per_s": 0, "samples_per_s": 0, "grid_res": 0}]', "no number for psnr"),
                                        (b"\xff\xfe", "not valid JSON")])
def test_a_corrupt_file_is_one_line_naming_it(tmp_path, text, why):
    path = tmp_path / "metrics.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(InputError) as info:
        read_metrics(tmp_path)
    message = str(info.value)
    assert str(path) in message and why in message and "\n" not in message


def test_tally_round_trips_through_checkpoint_arrays():
    tally = EpochTally(rays=1024, samples=40960, colors=3000, loss=12.375, seconds=1.5)
    state = tally.as_state()
    assert all(isinstance(a, np.ndarray) and a.dtype.kind in "if" for a in state.values())
    assert EpochTally.from_state(state) == tally
    assert EpochTally.from_state({}) is None  # a checkpoint from before tallies were saved
