"""What a run folder holds and survives: it renders without its dataset, old checkpoints still load, bad
checkpoints and records are one-line refusals, a lost record is measured again, and a full disk ends in
one line that leaves neither temporary files nor records of missing checkpoints."""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import imageio.v3 as iio
import numpy as np
import pytest

from radiance.cli import main
from radiance.train.checkpoint_files import latest_epoch
from radiance.train.records import read_metrics

pytestmark = pytest.mark.slow


def copy_run(run, dest, data=None):
    """config.json, records and the newest checkpoint of ``run`` in ``dest``; data: another dataset path."""
    (dest / "ckpt").mkdir(parents=True)
    cfg = json.loads((run / "config.json").read_text())
    if data is not None:
        cfg["data"] = str(data)
    (dest / "config.json").write_text(json.dumps(cfg))
    for name in ("metrics.json", "metrics.csv"):
        shutil.copy(run / name, dest / name)
    shutil.copy(run / "ckpt" / "epoch_006.npz", dest / "ckpt")
    return dest


def rewrite_checkpoint(path, change):
    """Apply change(dict of arrays) -> dict to the checkpoint at ``path``."""
    with np.load(path, allow_pickle=False) as npz:
        arrays = change({k: npz[k] for k in npz.files})
    with open(path, "wb") as fh:
        np.savez(fh, allow_pickle=False, **arrays)


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_a_run_renders_its_orbit_without_its_dataset(run, tmp_path, capsys):
    with np.load(run / "ckpt" / "epoch_006.npz", allow_pickle=False) as npz:
        assert {"geometry.box_min", "geometry.box_max", "scene.world_from_cam", "scene.intrinsics", "scene.size",
                "scene.frame.center", "scene.frame.up", "scene.bounds", "config", "tally.rays"} <= set(npz.files)
    with_data = copy_run(run, tmp_path / "with")
    gone = copy_run(run, tmp_path / "gone", data=tmp_path / "moved_away")
    assert main(["render", str(with_data), "--frames", "3", "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["render", str(gone), "--frames", "3", "--no-progress"]) == 0
    note = [line for line in capsys.readouterr().err.splitlines() if "held-out views skipped" in line]
    assert len(note) == 1 and str(tmp_path / "moved_away") in note[0]
    index = json.loads((gone / "render" / "test" / "index.json").read_text())
    assert index["views"] == [] and "moved_away" in index["skipped"]
    orbit = iio.imread(with_data / "render" / "orbit.gif", index=None)
    assert orbit.shape[0] == 3 and orbit.std() > 5
    np.testing.assert_array_equal(iio.imread(gone / "render" / "orbit.gif", index=None), orbit)

    # a checkpoint from before runs described themselves is placed by its dataset, as it was
    old = copy_run(run, tmp_path / "old")
    rewrite_checkpoint(old / "ckpt" / "epoch_006.npz",
                       lambda a: {k: v for k, v in a.items() if not k.startswith(("scene.", "geometry.", "tally."))
                                  and k != "config"})
    assert main(["render", str(old), "--frames", "3", "--no-progress"]) == 0
    np.testing.assert_array_equal(iio.imread(old / "render" / "orbit.gif", index=None), orbit)
    scores = [[v["psnr"] for v in json.loads((r / "render" / "test" / "index.json").read_text())["views"]]
              for r in (old, with_data)]
    assert len(scores[0]) == 2 and scores[0] == pytest.approx(scores[1], abs=1e-6)  # threads add in any order
    old_gone = copy_run(old, tmp_path / "old_gone", data=tmp_path / "moved_away")
    capsys.readouterr()
    assert main(["render", str(old_gone), "--no-progress"]) == 2
    assert "moved_away" in one_line(capsys)


def test_non_finite_and_mismatched_checkpoints_are_refused_naming_the_file(run, tmp_path, capsys):
    diverged = copy_run(run, tmp_path / "nan")
    rewrite_checkpoint(diverged / "ckpt" / "epoch_006.npz",
                       lambda a: {**a, "field.density": np.full_like(a["field.density"], np.nan)})
    assert main(["render", str(diverged), "--no-progress"]) == 2
    err = one_line(capsys)
    assert "epoch_006.npz" in err and "non-finite" in err and "field.density" in err
    assert not (diverged / "render").exists()

    other = copy_run(run, tmp_path / "shape")
    cfg = json.loads((other / "config.json").read_text())
    cfg["field"]["features"] = 4  # the checkpoint's feature grid has 6 channels
    (other / "config.json").write_text(json.dumps(cfg))
    assert main(["render", str(other), "--no-progress"]) == 2
    err = one_line(capsys)
    assert "epoch_006.npz" in err and "does not match" in err


def test_a_record_lost_between_checkpoint_and_metrics_is_measured_again(run, tmp_path):
    lost = copy_run(run, tmp_path / "lost")
    records = json.loads((run / "metrics.json").read_text())
    (lost / "metrics.json").write_text(json.dumps(records[:-1]))  # killed after the checkpoint, before its record
    assert main(["fit", "--resume", str(lost), "--no-progress"]) == 0  # six epochs done: only the record
    again = json.loads((lost / "metrics.json").read_text())
    assert [r["epoch"] for r in again] == [r["epoch"] for r in records]
    for key in ("loss", "elapsed_s", "rays_per_s", "grid_res", "epoch_fraction"):
        assert again[-1][key] == records[-1][key], key
    assert again[-1]["psnr"] == pytest.approx(records[-1]["psnr"], abs=1e-6)


@pytest.mark.parametrize("text", ["{truncated", "[1, 2, 3]", '[{"epoch": 1, "psnr": "?"}]'])
def test_resume_refuses_corrupt_records_in_one_line(run, tmp_path, capsys, text):
    bad = copy_run(run, tmp_path / "bad")
    (bad / "metrics.json").write_text(text)
    assert main(["fit", "--resume", str(bad), "--epochs", "7", "--no-progress"]) == 2
    assert str(bad / "metrics.json") in one_line(capsys)
    assert latest_epoch(bad) == 6 and (bad / "metrics.json").read_text() == text  # nothing changed


@pytest.fixture
def small_disk(tmp_path):
    """A 2 MiB tmpfs folder (needs root); skipped where it cannot be mounted."""
    disk = tmp_path / "disk"
    disk.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2M", "tmpfs", str(disk)], capture_output=True,
                          text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({done.stderr.strip() or done.returncode})")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], check=False)


def stray_files(folder) -> list[str]:
    return [str(p) for p in folder.rglob("*") if ".tmp" in p.name or p.name.startswith(".render")]


def test_full_disk_during_a_fit_is_one_line_and_leaves_a_consistent_run(data, small_disk, capsys):
    out = small_disk / "run"  # two 16^3 checkpoints fit in 2 MiB, not the third at 32^3
    assert main(["fit", str(data), "--out", str(out), "--preset", "tiny", "--epochs", "3", "--no-progress"]) == 2
    err = one_line(capsys)
    assert "disk is full" in err and str(out) in err
    assert stray_files(out) == []
    saved = {int(p.stem[6:]) for p in (out / "ckpt").glob("epoch_*.npz")}
    assert saved and {r.epoch for r in read_metrics(out)} <= saved  # no record of a checkpoint not there


def test_full_disk_during_a_render_is_one_line_and_leaves_nothing(run, small_disk, capsys):
    copy = copy_run(run, small_disk / "run")
    free = os.statvfs(small_disk)
    with open(small_disk / "filler", "wb") as fh:  # leave ~32 KiB: less than the renders need
        fh.write(b"\0" * max(0, free.f_bavail * free.f_frsize - 32 * 1024))
    assert main(["render", str(copy), "--frames", "8", "--no-progress"]) == 2
    err = one_line(capsys)
    assert "disk is full" in err and str(copy) in err
    assert stray_files(copy) == [] and not (copy / "render").exists()
