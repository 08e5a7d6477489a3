"""The batch size suits the dataset: a small dataset's epoch still takes enough optimizer steps."""

import pytest

from radiance.cli import main
from radiance.train.checkpoint import load_checkpoint
from radiance.train.checkpoint_files import checkpoint_path
from radiance.train.rays import MIN_BATCH_RAYS, MIN_STEPS_PER_EPOCH, batch_size


def test_batch_size_clamps_between_floor_and_setting():
    assert batch_size(4_000_000, 16384) == 16384  # a large dataset: the setting
    assert batch_size(36 * 64 * 64, 16384) == 2304  # 147 k rays: 64 steps per epoch
    assert batch_size(8 * 32 * 32, 16384) == MIN_BATCH_RAYS  # tiny: not below the floor
    assert batch_size(8 * 32 * 32, 512) == 512  # a setting under the floor is kept (tiny preset, NeRF)
    for rays in (10_000, 147_456, 1_000_000):
        b = batch_size(rays, 16384)
        assert MIN_BATCH_RAYS <= b <= 16384
        assert -(-rays // b) >= min(MIN_STEPS_PER_EPOCH, -(-rays // MIN_BATCH_RAYS))


@pytest.mark.slow
def test_small_dataset_fit_takes_floor_sized_steps(data, tmp_path):
    """8 photos of 32x32 (8192 rays) under the default 4096-ray setting: 8 steps of 1024 rays per epoch,
    where the setting alone made two."""
    out = tmp_path / "run"
    assert main(["fit", str(data), "--out", str(out), "--epochs", "2", "--grid-res", "16", "--no-progress"]) == 0
    state = load_checkpoint(checkpoint_path(out, 2))
    assert int(state["step"]) == 2 * 8
    assert int(state["tally.rays"]) == 8192  # the second epoch: one pass over every training ray
