"""The MLP NeRF through the shared trainer, renderer and CLI on a tiny Mitsuba scene, and `radiance compare`."""

from __future__ import annotations

import json

import drjit as dr
import imageio.v3 as iio
import mitsuba as mi
import numpy as np
import pytest

from radiance.cli import main
from radiance.train.checkpoint_files import latest_epoch
from radiance.train.fit import train_step
from radiance.train.optim import make_optimizer, set_learning_rates
from radiance.train.rays import training_rays
from radiance.train.records import read_metrics
from radiance.train.registry import build_model
from radiance.train.run import load_run, restore_run
from radiance.train.scene import resolve_background, scene_of
from radiance.config import RunConfig
from radiance.data import load_dataset
from radiance.metrics import psnr
from radiance.render.image import render_image

pytestmark = pytest.mark.slow  # every test here fits or renders


@pytest.fixture(scope="module")
def run(data, tmp_path_factory):
    """A 3-epoch tiny NeRF fit of the shared table dataset (this module's `run`)."""
    out = tmp_path_factory.mktemp("nerf") / "run"
    assert main(["fit", str(data), "--out", str(out), "--model", "nerf", "--preset", "tiny", "--epochs", "3",
                 "--no-progress"]) == 0
    return out


def test_nerf_beats_the_mean_colour_baseline(data, run):
    ds = load_dataset(data)
    mean = ds.images[ds.train].reshape(-1, 3).mean(axis=0)
    baseline = np.mean([psnr(np.broadcast_to(mean, ds.images[i].shape), ds.images[i]) for i in ds.test])
    records = json.loads((run / "metrics.json").read_text())
    assert [r["epoch"] for r in records] == [1, 2, 3]
    assert records[-1]["psnr"] > baseline + 3, (records[-1]["psnr"], baseline)
    assert records[-1]["loss"] < records[0]["loss"]
    assert records[-1]["grid_res"] == 0 and records[-1]["samples_per_s"] > records[-1]["rays_per_s"]
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["model"] == "nerf" and cfg["nerf"]["layers"] == RunConfig.tiny("nerf").nerf.layers
    with np.load(run / "ckpt" / "epoch_003.npz", allow_pickle=False) as npz:
        assert {"field.coarse", "field.fine", "opt.nerf.coarse.m", "opt.nerf.fine.v"} <= set(npz.files)


def test_checkpoint_renders_the_same_image_and_render_writes_files(data, run):
    cfg, ds = load_run(run)
    field, opt, bg = restore_run(run, cfg, ds, 3)
    first = render_image(field, ds.cameras[ds.test[0]], bg, 1024)[0]
    field2, _, bg2 = restore_run(run, cfg, ds, 3)
    second = render_image(field2, ds.cameras[ds.test[0]], bg2, 333)[0]  # other chunking, same image
    assert first.std() > 0.05
    np.testing.assert_allclose(first, second, atol=1e-5)
    assert main(["render", str(run), "--frames", "2", "--no-progress"]) == 0
    index = json.loads((run / "render" / "test" / "index.json").read_text())
    assert index["epoch"] == 3 and len(index["views"]) == 2
    assert iio.imread(run / "render" / "orbit.gif", index=None).shape[0] == 2


def test_nerf_steady_state_steps_compile_no_new_kernels(data):
    cfg = RunConfig.tiny("nerf")
    ds = load_dataset(data)
    model = build_model(cfg, scene_of(ds))
    background = resolve_background(cfg, ds)
    opt = make_optimizer(model, model.field.initial_params(), background)
    rays = training_rays(ds)
    perm = mi.UInt32(np.random.default_rng(0).permutation(rays.count).astype(np.uint32))

    def step(i):  # rays hitting the box, hence array sizes, change from step to step
        set_learning_rates(opt, model, i / 10)
        loss, _ = train_step(model, opt, rays, perm, 256 * i, 256, i, background)
        return float(loss[0])

    for i in range(3):
        step(i)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()
    for i in range(3, 6):
        step(i)
    history = dr.kernel_history()
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    compiled = [k for k in history if k["type"] == dr.KernelType.JIT
                and (not k.get("cache_hit", False) or k.get("cache_disk", False))]
    assert history and not compiled


def test_budget_stops_cleanly_with_an_evaluated_checkpoint(data, tmp_path):
    out = tmp_path / "budget"
    assert main(["fit", str(data), "--out", str(out), "--model", "nerf", "--preset", "tiny", "--epochs", "40",
                 "--budget", "0.02", "--no-progress"]) == 0
    records = read_metrics(out)
    last = records[-1]
    assert last.epoch < 40 and last.elapsed_s >= 0.02 * 60
    assert latest_epoch(out) == last.epoch and np.isfinite(last.psnr)
    assert main(["fit", "--resume", str(out), "--no-progress"]) == 0  # already spent: nothing more to do
    assert read_metrics(out) == records


def test_compare_writes_summary_plot_and_side_by_side(data, tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", str(data), "--models", "grid,nerf", "--epochs", "1,3", "--preset", "tiny",
                 "--budget", "0.03", "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["models"] == ["grid", "nerf"] and summary["epochs"] == [1, 3]
    nerf = summary["runs"]["nerf"]
    assert nerf["stopped_by_budget"] and nerf["epochs_trained"] < 3
    assert summary["comparison"] == "equal time" and "budget" in summary["reason"]
    for r in summary["runs"].values():
        assert r["final"]["train_s"] >= 0.03 * 60 or not r["stopped_by_budget"]
        assert r["rays_per_s"] > 0 and r["samples_per_s"] > 0 and r["peak_memory_gib"] > 0.05
        assert latest_epoch(r["run_dir"]) >= 1  # normal run folders
    assert nerf["at_epochs"]["3"] is None
    text = (out / "summary.md").read_text()
    assert "equal time" in text and "| nerf |" in text and "| grid |" in text
    assert iio.imread(out / "psnr_vs_time.png").shape[2] in (3, 4)
    side = iio.imread(out / "side_by_side.png")
    assert side.shape[:2] == (32, 3 * 32 + 2 * 4) and side[:, :32].std() > 5  # truth | grid | nerf
    assert "equal time" in capsys.readouterr().out


def test_bad_flags_are_one_line_errors(data, tmp_path, capsys):
    assert main(["compare", str(data), "--models", "grid,voxels", "--out", str(tmp_path / "c")]) == 2
    assert main(["compare", str(data), "--epochs", "0,5", "--out", str(tmp_path / "c")]) == 2
    assert main(["fit", str(data), "--out", str(tmp_path / "a"), "--nerf-layers", "2"]) == 2
    assert main(["fit", str(data), "--out", str(tmp_path / "b"), "--model", "nerf", "--grid-res", "8"]) == 2
    assert main(["fit", str(data), "--out", str(tmp_path / "d"), "--model", "nerf", "--preset", "tiny",
                 "--nerf-skip", "7", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 5 and all(": error: " in line for line in err)
