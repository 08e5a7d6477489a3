"""Fitting and rendering a tiny Mitsuba scene end to end: quality, files, checkpoints, resume, kernels."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from radiance.cli import main
from radiance.config import RunConfig
from radiance.train.checkpoint import load_checkpoint, restore, save_checkpoint
from radiance.train.checkpoint_files import latest_epoch
from radiance.train.fit import train_step
from radiance.train.optim import make_optimizer, set_learning_rates
from radiance.train.rays import training_rays
from radiance.train.records import read_metrics
from radiance.train.registry import build_model
from radiance.train.run import load_run, open_run
from radiance.train.scene import resolve_background, scene_of
from radiance.data import load_dataset
from radiance.metrics import psnr
from radiance.render.image import render_image
from radiance.schedule import default_epochs

pytestmark = pytest.mark.slow  # every test here fits or renders


def test_fit_beats_mean_colour_by_a_wide_margin(data, run):
    ds = load_dataset(data)
    mean = ds.images[ds.train].reshape(-1, 3).mean(axis=0)
    baseline = np.mean([psnr(np.broadcast_to(mean, ds.images[i].shape), ds.images[i]) for i in ds.test])
    records = json.loads((run / "metrics.json").read_text())
    assert [r["epoch"] for r in records] == list(range(1, 7))
    assert {"epoch", "psnr", "ssim", "loss", "elapsed_s"} <= set(records[0])
    assert records[-1]["psnr"] > baseline + 6, (records[-1]["psnr"], baseline)
    assert records[-1]["loss"] < records[0]["loss"]
    assert (run / "metrics.csv").read_text().startswith("epoch,psnr,ssim,loss,elapsed_s")
    assert sorted(p.name for p in (run / "ckpt").iterdir()) == [f"epoch_{e:03d}.npz" for e in range(1, 7)]


def test_checkpoint_round_trip_renders_the_same_image(data, run):
    cfg, ds = load_run(run)
    restored = open_run(run, 6, cfg, ds)
    first = render_image(restored.model.field, ds.cameras[ds.test[0]], restored.background, 4096)[0]
    save_checkpoint(run / "copy.npz", restored.model, restored.opt, 6, 0, 0.0)
    fresh = open_run(run, 6, cfg, ds)  # a fresh field from the saved file
    state = load_checkpoint(run / "copy.npz")
    opt2 = restore(fresh.model, state, resolve_background(cfg, ds), run / "copy.npz")
    fresh.model.field.load(opt2)
    second = render_image(fresh.model.field, ds.cameras[ds.test[0]], fresh.background, 4096)[0]
    assert first.std() > 0.05  # a real image, not the background alone
    assert np.allclose(first, second, atol=1e-6)
    (run / "copy.npz").unlink()


def test_checkpoints_are_plain_numeric_arrays(run):
    with np.load(run / "ckpt" / "epoch_006.npz", allow_pickle=False) as npz:  # no pickled objects inside
        kinds = {npz[key].dtype.kind for key in npz.files}
    assert kinds <= set("biuf")


def test_a_non_numeric_state_is_refused_before_anything_is_written(run, tmp_path):
    restored = open_run(run, 6)
    field = restored.model.field
    state = field.state
    field.state = lambda o: {**state(o), "note": np.array(["text"], dtype=object)}
    with pytest.raises(TypeError, match="field.note"):
        save_checkpoint(tmp_path / "ckpt" / "epoch_001.npz", restored.model, restored.opt, 1, 0, 0.0)
    assert not (tmp_path / "ckpt").exists()


def test_render_writes_every_file(run):
    assert main(["render", str(run), "--frames", "4", "--no-progress"]) == 0
    test = run / "render" / "test"
    index = json.loads((test / "index.json").read_text())
    assert index["epoch"] == 6 and len(index["views"]) == 2
    for view in index["views"]:
        assert view["source"].startswith("test_")
        for key in ("image", "exr", "depth_exr", "depth_png", "error"):
            assert (test / view[key]).stat().st_size > 0
    assert (test / "metrics.csv").is_file() and "| mean |" in (test / "metrics.md").read_text()
    import imageio.v3 as iio

    assert iio.imread(run / "render" / "orbit.gif", index=None).shape[0] == 4


# 3 epochs of 256 steps: a signal sent once the progress bar shows step 3 lands mid-epoch, however far the
# fit has run on while the bar waited for its next refresh (up to 0.1 s; a whole 16-step epoch on a fast machine)
LONG_EPOCHS = ("--epochs", "3", "--batch-rays", "32")


@pytest.fixture(scope="module")
def whole(data, tmp_path_factory):
    """An uninterrupted 3-epoch tiny fit of ``data``: what interrupted and resumed fits must reproduce."""
    out = tmp_path_factory.mktemp("whole") / "whole"
    assert main(["fit", str(data), "--out", str(out), "--preset", "tiny", *LONG_EPOCHS, "--no-progress"]) == 0
    return out


def start_fit(data, out, log, *flags) -> subprocess.Popen:
    """A `radiance fit` child process of the tiny preset, its progress bar (stderr) going to the file ``log``."""
    cmd = [sys.executable, "-m", "radiance.cli", "fit", str(data), "--out", str(out), "--preset", "tiny", *flags]
    with open(log, "w") as fh:
        return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=fh)


def wait_for_steps(proc: subprocess.Popen, log, n: int, timeout: float = 300) -> None:
    """Return once the child's progress bar in ``log`` shows n steps done (AssertionError if it never does)."""
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        done = [int(k) for k in re.findall(r"(\d+)/\d+ \[", log.read_text(errors="replace"))]
        if done and max(done) >= n:
            return
        time.sleep(0.05)
    raise AssertionError(f"the fit showed no {n} steps (exit {proc.poll()}): {log.read_text()[-400:]}")


def same_epochs(run, reference) -> None:
    """The whole-epoch records of two runs agree (as the kill test's do)."""
    got = [r for r in read_metrics(run) if r.epoch_fraction == 1]
    want = [r for r in read_metrics(reference) if r.epoch_fraction == 1]
    assert [r.epoch for r in got] == [r.epoch for r in want] == [1, 2, 3]
    for g, w in zip(got, want):
        assert g.psnr == pytest.approx(w.psnr, abs=1e-3) and g.loss == pytest.approx(w.loss, rel=1e-4)


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_the_fit_at_a_step_and_resume_finishes_it_as_if_uninterrupted(data, whole, tmp_path, signum,
                                                                                       code):
    out, log = tmp_path / "run", tmp_path / "fit.log"
    proc = start_fit(data, out, log, *LONG_EPOCHS)
    wait_for_steps(proc, log, 3)
    proc.send_signal(signum)
    assert proc.wait(timeout=600) == code
    err = log.read_text(errors="replace")
    assert "interrupted" in err and "Traceback" not in err
    records = read_metrics(out)
    assert records and latest_epoch(out) == records[-1].epoch  # what was done is measured and saved
    assert records[-1].epoch_fraction < 1 or records[-1].epoch > 1
    assert main(["fit", "--resume", str(out), "--no-progress"]) == 0  # finishes the cut-short epoch first
    same_epochs(out, whole)


def test_a_second_fit_into_a_folder_in_use_is_refused(data, tmp_path):
    out, log = tmp_path / "run", tmp_path / "first.log"
    first = start_fit(data, out, log, "--epochs", "1000")  # still running when the second comes, however fast
    wait_for_steps(first, log, 1)
    second = subprocess.run([sys.executable, "-m", "radiance.cli", "fit", str(data), "--out", str(out), "--preset",
                             "tiny", "--epochs", "2", "--no-progress"], capture_output=True, text=True)
    errors = [line for line in second.stderr.splitlines() if ": error: " in line]
    assert first.poll() is None, "the first fit ended before the second started; the test proves nothing"
    assert second.returncode == 2 and len(errors) == 1 and "in use" in errors[0], second.stderr
    assert "Traceback" not in second.stderr
    first.send_signal(signal.SIGINT)  # the first fit went on undisturbed, and the folder holds what it did
    assert first.wait(timeout=600) == 130
    records = read_metrics(out)
    assert records and latest_epoch(out) == records[-1].epoch


def test_resume_after_a_kill_matches_the_uninterrupted_run(data, whole, tmp_path):
    killed = tmp_path / "killed"
    cmd = [sys.executable, "-m", "radiance.cli", "fit", str(data), "--out", str(killed), "--preset", "tiny",
           *LONG_EPOCHS, "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not (killed / "ckpt" / "epoch_001.npz").exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL  # killed mid-run, not finished
    done = latest_epoch(killed)
    assert 1 <= done < 3
    for path in (killed / "ckpt").glob("epoch_*.npz"):
        load_checkpoint(path)  # every visible checkpoint is whole
    assert main(["fit", "--resume", str(killed), "--no-progress"]) == 0
    records = json.loads((killed / "metrics.json").read_text())
    reference = json.loads((whole / "metrics.json").read_text())
    assert [r["epoch"] for r in records] == [1, 2, 3]
    for got, want in zip(records, reference):
        assert got["psnr"] == pytest.approx(want["psnr"], abs=1e-3)
        assert got["loss"] == pytest.approx(want["loss"], rel=1e-4)


def test_a_background_detail_grid_is_fitted_resumed_as_if_uninterrupted_and_rendered(data, tmp_path):
    flags = ["--outer-res", "8", "--outer-detail", "24", "--background", "learned", "--epochs", "3"]
    whole, part, log = tmp_path / "whole", tmp_path / "part", tmp_path / "fit.log"
    assert main(["fit", str(data), "--out", str(whole), "--preset", "tiny", *flags, "--no-progress"]) == 0
    proc = start_fit(data, part, log, *flags)
    wait_for_steps(proc, log, 3)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=600) == 130
    assert main(["fit", "--resume", str(part), "--no-progress"]) == 0
    same_epochs(part, whole)
    detail = load_checkpoint(part / "ckpt" / "epoch_003.npz")["field.outer_detail"]
    assert detail.shape == (24 ** 3, 4) and 0 < np.count_nonzero(detail.any(axis=1)) < 24 ** 3  # looked-up rows
    assert json.loads((part / "config.json").read_text())["field"]["outer_detail"] == 24
    assert main(["render", str(part), "--no-orbit", "--no-progress"]) == 0


def test_fit_refuses_a_folder_that_holds_a_fit_and_resume_checks_flags(data, run, capsys):
    assert main(["fit", str(data), "--out", str(run), "--preset", "tiny", "--no-progress"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["fit", "--resume", str(run), "--epochs", "2", "--no-progress"]) == 2
    assert main(["fit", str(data), "--resume", str(run), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("radiance fit: error:") for line in err)


def test_bad_checkpoint_is_one_line_error(run, tmp_path, capsys):
    broken = tmp_path / "broken"
    (broken / "ckpt").mkdir(parents=True)
    (broken / "config.json").write_text((run / "config.json").read_text())
    (broken / "ckpt" / "epoch_001.npz").write_bytes(b"not a zip file")
    assert main(["render", str(broken), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "epoch_001.npz" in err and "corrupt" in err
    assert main(["render", str(tmp_path / "nothing")]) == 2


@pytest.mark.parametrize("background_grid, detail", [(False, 0), (True, 0), (True, 24), (True, 208)])
def test_steady_state_steps_compile_no_new_kernels(data, background_grid, detail):
    cfg = RunConfig.tiny()
    if background_grid:  # as photos get it: background grid, distortion and box-entropy terms; a detail grid
        # in rows of its own (24^3) or hashed (208^3 cells in 2^23 rows)
        cfg.field.outer_res, cfg.fit.distortion_weight, cfg.fit.entropy_weight = 8, 0.01, 0.01
        cfg.field.outer_detail = detail
    ds = load_dataset(data)
    model = build_model(cfg, scene_of(ds))
    model.field.entropy_on = background_grid  # fit() switches it on half an epoch into the run
    background = resolve_background(cfg, ds)
    opt = make_optimizer(model, model.field.initial_params(), background)
    rays = training_rays(ds)
    perm = mi.UInt32(np.random.default_rng(0).permutation(rays.count).astype(np.uint32))

    def step(i):
        set_learning_rates(opt, model, i / 10)  # new rates each step, as in fit()
        loss, out = train_step(model, opt, rays, perm, 256 * i, 256, i, background)
        assert (out.entropy is not None) == background_grid
        return float(loss[0])

    for i in range(3):
        step(i)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()
    for i in range(3, 6):
        step(i)
    history = dr.kernel_history()
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    # A kernel new to this process counts even when the disk cache (~/.drjit) had it from an earlier run.
    compiled = [k for k in history if k["type"] == dr.KernelType.JIT
                and (not k.get("cache_hit", False) or k.get("cache_disk", False))]
    assert history and not compiled


def test_course_scripts_wrap_the_cli(run):
    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, str(root / "scripts" / "eval.py"), str(run), "--no-orbit", "--no-progress"],
                          capture_output=True, text=True)
    assert done.returncode == 0 and "renders written to" in done.stdout
    done = subprocess.run([sys.executable, str(root / "scripts" / "fit.py")], capture_output=True, text=True)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1


def test_default_grid_follows_the_pixel_footprint_and_is_saved(data, tmp_path):
    out = tmp_path / "auto"
    assert main(["fit", str(data), "--out", str(out), "--epochs", "1", "--batch-rays", "1024", "--no-progress"]) == 0
    field = json.loads((out / "config.json").read_text())["field"]
    ds = load_dataset(data)
    centre = ds.bbox.mean(axis=0)
    footprint = np.median([np.linalg.norm(c.center - centre) / c.fx for c in ds.cameras])  # world units per pixel
    expected = round(float((ds.bbox[1] - ds.bbox[0]).max()) / footprint)
    assert 16 <= expected < 64  # 32-pixel photos: far coarser than the cap
    assert field["grid_res"] == expected and field["grid_res_start"] == round(0.4 * expected)
    assert json.loads((out / "metrics.json").read_text())[-1]["grid_res"] == expected


def test_a_fit_without_epochs_sizes_them_to_the_dataset_and_saves_the_number(data, tmp_path, capsys):
    out = tmp_path / "sized"
    assert main(["fit", str(data), "--out", str(out), "--budget", "0.02", "--no-progress"]) == 0
    ds = load_dataset(data)
    epochs = default_epochs(len(ds.train) * ds.width * ds.height)
    assert json.loads((out / "config.json").read_text())["fit"]["epochs"] == epochs
    assert f" {epochs} epochs: about" in capsys.readouterr().out  # the plan line names them
