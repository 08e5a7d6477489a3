"""``radiance run``'s default schedule (radiance.schedule): about 500 px (coarser where an epoch would exceed
RUN_EPOCH_RAYS), a 20-minute budget and the epochs it holds, the plan printed before the fit; and what the run checks and locks before it writes anything."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import asdict, replace

import numpy as np
import pytest
from builders import noise_photo
from PIL import Image

from radiance import camera
from radiance.cli import main
from radiance.config import RunConfig
from radiance.errors import InputError
from radiance.pipeline import RunOptions, as_settings, fit_config, planned_epochs, run_pipeline
from radiance.poses import PosesOptions
from radiance.data import training_size
from radiance.cores import sgemm_gflops
from radiance.schedule import (MEASURED_RATES, RUN_BUDGET_MINUTES, RUN_EPOCH_RAYS, budget_epochs,
                               default_downscale, default_epochs, expected_rate, fit_epochs, plan_text)


def test_the_default_downscale_is_the_whole_number_nearest_500_px_unless_an_epoch_would_be_too_long():
    few = 100_000  # pixels in all: never more than an epoch holds
    assert [default_downscale(n, few) for n in (4032, 1280, 1000, 720, 400, 100)] == [8, 3, 2, 1, 1, 1]
    # beer: 62 training photos of 711 x 1265; 500 px is downscale 3, 6.2 M rays an epoch; 8 holds 0.87 M
    assert default_downscale(1265, 62 * 711 * 1265) == 8
    assert 62 * (711 // 8) * (1265 // 8) <= RUN_EPOCH_RAYS < 62 * (711 // 7) * (1265 // 7)
    assert default_downscale(4032, 53 * 4032 * 3024) == 26  # 53 phone photos of 12 MP: 155 x 116 px
    assert default_downscale(4032, RUN_EPOCH_RAYS * 64) == 8  # exactly 8^2 epochs' worth: the 500 px rule


def test_a_fit_without_epochs_trains_about_8_m_rays_in_whole_epochs():
    assert default_epochs(100 * 200 * 200) == 2  # the 200-px object benchmark: 4 M rays an epoch
    assert default_epochs(40 * 100 * 100) == 20  # small sets take the course's 20 epochs, no more
    assert default_epochs(36 * 64 * 64) == 20
    assert default_epochs(62 * 90 * 160) == 9  # beer at downscale 8
    assert default_epochs(71 * 720 * 1280) == 1  # never none
    assert fit_epochs(0, 100 * 200 * 200) == 2 and fit_epochs(15, 100 * 200 * 200) == 15  # --epochs wins


def test_budget_epochs_fill_the_budget_at_the_rate_expected_on_these_cores():
    rate, then = MEASURED_RATES["grid+background"]
    assert budget_epochs(int(rate * 60), 20.0, "grid+background", then) == 20  # a minute an epoch: 20 of them
    assert budget_epochs(int(rate * 60) + 1, 20.0, "grid+background", then) == 19
    assert budget_epochs(int(rate * 60), 20.0, "grid+background", None) == 20  # CUDA: the rate as measured
    assert budget_epochs(int(rate * 60), 20.0, "grid+background", then / 2) == 10  # cores half as fast: half
    assert budget_epochs(10**9, 20.0, "grid", then) == 1  # never none: the budget then stops the one epoch
    assert budget_epochs(int(rate * 60), 20.0, "a-plugin", 50.0) == budget_epochs(int(rate * 60), 20.0, "nerf", 50.0)


def test_the_cores_speed_is_measured():
    gflops = sgemm_gflops()
    assert 0.5 < gflops < 1e5 and sgemm_gflops() == gflops  # once a process
    rate, then = MEASURED_RATES["grid"]
    assert expected_rate("grid", gflops) == pytest.approx(rate * gflops / then)


def test_the_plan_names_images_rays_epochs_and_the_time_it_expects():
    # The beer capture at downscale 3: 62 of 71 photos train, 240 x 426 each, with a background grid, on cores
    # half as fast as those the rate was measured on; two epochs take longer than the budget.
    rays = 62 * 240 * 426
    measured, then = MEASURED_RATES["grid+background"]
    rate = measured / 2
    text = plan_text(62, 71, 240, 426, 2, 20.0, "grid+background", then / 2)
    assert text.startswith(f"plan: 62 training images of 71 at 240x426 px, {rays / 1e6:.2f} M rays per epoch, "
                           f"2 epochs: about {2 * rays / rate / 60:.0f} min of training at an expected "
                           f"{rate / 1e3:.3g}k rays/s (these cores' sgemm {then / 2:.0f} GFLOP/s; grid+background "
                           f"trained at {measured / 1e3:.3g}k where it ran at {then:g})")
    assert text.endswith(f"the 20-minute budget stops it first, at about {1200 * rate / rays:.2g} epochs")
    grid = MEASURED_RATES["grid"][0]
    small = plan_text(10, 12, 48, 48, 6, 0.0, "grid", None)
    assert small.endswith(f"about {6 * 10 * 48 * 48 / grid:.0f} s of training at an expected {grid / 1e3:.3g}k "
                          "rays/s (grid, as on 2 CPU cores)")
    assert plan_text(10, 12, 48, 48, 6, 20.0, "grid", 50.0).endswith("within the 20-minute budget")


def write_scene(root, n: int, size: tuple[int, int]) -> None:
    """An LLFF scene folder of ``n`` flat (width, height) photos on an orbit: what `radiance poses` leaves."""
    w, h = size
    cams = [camera.Camera(p, w, w, w / 2, h / 2, w, h) for p in camera.orbit_poses((0, 0, 0), 4.0, 20.0, n)]
    (root / "images").mkdir(parents=True)
    for i in range(n):
        Image.new("RGB", size, (i, 100, 200)).save(root / "images" / f"{i:04d}.png")
    np.save(root / "poses_bounds.npy", np.stack([camera.to_llff_row(c, 1.0, 8.0) for c in cams]),
            allow_pickle=False)


def options(tmp_path, cfg: RunConfig, **kwargs) -> RunOptions:
    return RunOptions(tmp_path / "photos", tmp_path / "scene", PosesOptions(), cfg, **kwargs)


def test_fit_config_fills_in_the_schedule_from_the_posed_photos(tmp_path):
    # 14 train (every 8th held out): 10.5 M rays at full size; 500 px is downscale 2 (2.6 M rays an epoch),
    # more than an epoch may hold: 4 (0.66 M)
    write_scene(tmp_path / "scene", 16, (1000, 750))
    cfg = RunConfig.default()
    cfg.fit.budget_minutes = RUN_BUDGET_MINUTES
    auto = fit_config(options(tmp_path, cfg, auto_downscale=True, auto_epochs=True))
    n_train, _, width, height = training_size(tmp_path / "scene", 4)
    rays = n_train * width * height
    assert auto.downscale == 4 and n_train == 14 and width == 250
    rate = expected_rate("grid+background", sgemm_gflops())  # these cores' (measured once a process)
    assert auto.fit.epochs == min(default_epochs(rays), max(1, int(RUN_BUDGET_MINUTES * 60 * rate // rays)))
    assert cfg.fit.epochs == 0  # the requested config is left as it was (0: sized to the dataset)
    assert fit_config(options(tmp_path, cfg, res=300, auto_epochs=True)).downscale == 4  # at most 300 px
    short = replace(cfg, fit=replace(cfg.fit, budget_minutes=5.0))
    assert fit_config(options(tmp_path, short, auto_downscale=True, auto_epochs=True)).fit.epochs == max(
        1, int(5 * 60 * rate // rays))  # the budget's
    full = fit_config(options(tmp_path, cfg))  # 14 x 1000 x 750 rays: one epoch holds 8 M
    assert full.fit.epochs == 1 and full.downscale == 1
    asked = replace(cfg, fit=replace(cfg.fit, epochs=7))
    assert fit_config(options(tmp_path, asked)).fit.epochs == 7


def test_a_rerun_keeps_the_epochs_its_scene_was_planned_with(tmp_path):
    # the epochs the budget holds follow the cores' measured speed, which wanders: a rerun of the same scene
    # must find its fit as it was planned, not plan another (and refit from scratch when fewer)
    write_scene(tmp_path / "scene", 16, (1000, 750))
    cfg = RunConfig.default()
    cfg.fit.budget_minutes = RUN_BUDGET_MINUTES
    auto = options(tmp_path, cfg, auto_downscale=True, auto_epochs=True)
    now = fit_config(auto)
    earlier = replace(now, fit=replace(now.fit, epochs=now.fit.epochs + 3))  # planned on quieter cores
    recorded = as_settings(asdict(earlier))
    assert planned_epochs(now, auto, recorded).fit.epochs == now.fit.epochs + 3
    assert planned_epochs(now, auto, None) == now  # never ran
    other = as_settings(asdict(replace(earlier, fit=replace(earlier.fit, lr_grid=0.05))))
    assert planned_epochs(now, auto, other) == now  # another fit: planned afresh
    asked = options(tmp_path, replace(cfg, fit=replace(cfg.fit, epochs=5)), auto_downscale=True)
    assert planned_epochs(fit_config(asked), asked, recorded).fit.epochs == 5  # --epochs: the user's


def test_run_refuses_an_out_in_the_photo_folder_before_writing_there(tmp_path, capsys):
    photos = tmp_path / "photos"
    photos.mkdir()
    for i in range(6):
        noise_photo(photos / f"{i}.jpg", i, size=(40, 30))
    before = sorted(p.name for p in photos.iterdir())
    assert main(["run", str(photos), "--out", str(photos), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is the photo folder" in err[0], err
    assert sorted(p.name for p in photos.iterdir()) == before  # no run_state.json, no lock file


def test_a_second_run_on_a_locked_scene_is_refused_and_writes_nothing(tmp_path):
    photos, scene = tmp_path / "photos", tmp_path / "scene"
    photos.mkdir()
    for i in range(6):
        noise_photo(photos / f"{i}.jpg", i, size=(40, 30))
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time\nfrom radiance.files import folder_lock\n"
                               f"with folder_lock({str(scene)!r}):\n    print('held', flush=True)\n    time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(InputError, match="in use by another radiance process"):
            run_pipeline(options(tmp_path, RunConfig.tiny()))
        assert [p.name for p in scene.iterdir()] == [".radiance.lock"]  # the holder's lock file only
    finally:
        holder.kill()
        holder.wait()


def test_fit_prints_its_masks_and_plan_after_the_scene_frame(data, tmp_path, capsys):
    from radiance.data import load_dataset

    dataset = load_dataset(data)
    masks = tmp_path / "masks"
    masks.mkdir()
    for name in dataset.names:  # every pixel object: the photos are fitted as they are
        Image.new("L", (dataset.width, dataset.height), 255).save(masks / f"{name.rsplit('.', 1)[0]}.png")
    assert main(["fit", str(data), "--out", str(tmp_path / "run"), "--preset", "tiny", "--epochs", "1",
                 "--masks", str(masks), "--no-progress"]) == 0
    lines = capsys.readouterr().out.splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("scene frame: "))
    assert lines[k + 1] == "masks: <stem>.png per photo"
    n_train, n = len(dataset.train), len(dataset.names)
    rays = n_train * dataset.width * dataset.height
    plan = next(line for line in lines if line.startswith("plan: "))
    assert plan.startswith(f"plan: {n_train} training images of {n} at {dataset.width}x{dataset.height} px, "
                           f"{rays:,} rays per epoch, 1 epoch: about ")
