"""`radiance run PHOTOS --out SCENE` on 8 small beer photos and one that matches nothing: every stage,
skipping, re-running, resuming, and the report of it all in a real browser."""

from __future__ import annotations

import json
import os
import re

import pytest

from browser import MISSING, chromium, load, screenshot
from radiance.cli import main
from builders import BEER, noise_photo, small_beer

pytestmark = pytest.mark.skipif(not BEER.is_dir(), reason="beer photos not available")

# 360x640 photos pose in seconds; --res 32 trains on 18x32 images (downscale 20): one step an epoch.
ARGS = ["--matcher", "sequential", "--preset", "tiny", "--epochs", "1", "--res", "32", "--batch-rays", "4096",
        "--frames", "4", "--no-progress"]
ALL = ("poses", "fit", "render", "report")


def stages(err: str) -> dict[str, str]:
    """{stage: 'up to date' | 'running' | 'resuming'} from radiance run's stage lines."""
    return dict(re.findall(r"^\[\d/4\] (\w+): (up to date|running|resuming)", err, re.M))


def mtimes(scene):
    files = ["poses_bounds.npy", "run_grid/metrics.json", "run_grid/render/test/index.json", "report.html"]
    return {f: (scene / f).stat().st_mtime_ns for f in files}


@pytest.mark.slow
@pytest.mark.colmap
def test_run_skips_what_is_up_to_date_and_reruns_what_follows_a_change(tmp_path, capsys):
    photos, scene = tmp_path / "photos", tmp_path / "scene"
    names = small_beer(photos, range(0, 16, 2))
    noise_photo(photos / "zz_noise.jpg", 1)  # never registers: the report must name it
    run = ["run", str(photos), "--out", str(scene), *ARGS]

    assert main(run) == 0
    out, err = capsys.readouterr()
    assert stages(err) == dict.fromkeys(ALL, "running")
    assert out.strip().splitlines()[-1] == f"report: {scene / 'report.html'}"
    page = (scene / "report.html").read_text()
    assert "9 photos read; 8 registered by COLMAP (sequential matching)." in page
    assert "<td>zz_noise.jpg</td><td>not placed</td>" in page
    assert "mean reprojection error" in page and "(sparse/0/points3D.bin)" in page
    records = json.loads((scene / "run_grid" / "metrics.json").read_text())
    assert f"{records[-1]['psnr']:.2f} dB after 1 epoch" in page
    assert json.loads((scene / "run_grid" / "config.json").read_text())["downscale"] == 20
    first = mtimes(scene)

    assert main(run) == 0  # nothing changed: every stage skipped, nothing rewritten
    assert stages(capsys.readouterr().err) == dict.fromkeys(ALL, "up to date")
    assert mtimes(scene) == first

    os.utime(scene / "poses_bounds.npy")  # an input of fit: fit, render and report run again
    assert main(run) == 0
    assert stages(capsys.readouterr().err) == {"poses": "up to date", "fit": "running", "render": "running",
                                               "report": "running"}

    os.utime(photos / names[3])  # an input of poses: everything runs again
    assert main(run) == 0
    assert stages(capsys.readouterr().err) == dict.fromkeys(ALL, "running")

    assert main([*run, "--epochs", "2"]) == 0  # a longer fit continues from the last checkpoint
    assert stages(capsys.readouterr().err) == {"poses": "up to date", "fit": "resuming", "render": "running",
                                               "report": "running"}
    assert [r["epoch"] for r in json.loads((scene / "run_grid" / "metrics.json").read_text())] == [1, 2]
    assert "dB after 2 epochs" in (scene / "report.html").read_text()

    if MISSING:
        return  # test_report's browser test reports the skip
    with chromium() as driver:
        page = load(driver, scene / "report.html")
        images, problems = page.images, page.problems
        screenshot(driver, tmp_path / "run_report_first_screen.png")
        screenshot(driver, tmp_path / "run_report_full_page.png", full_page=True)
    print(f"\nscreenshots: {tmp_path / 'run_report_first_screen.png'}, {tmp_path / 'run_report_full_page.png'}")
    assert images and all(i["complete"] and i["width"] > 0 for i in images), images
    assert not problems, problems


def test_run_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys):
    photos = tmp_path / "photos"
    small_beer(photos, range(5), size=(90, 160))
    (tmp_path / "file").write_text("x")
    cases = [(tmp_path / "nope", tmp_path / "s1", "not a folder"),
             (photos, tmp_path / "file" / "s2", "cannot write")]
    for src, scene, message in cases:
        assert main(["run", str(src), "--out", str(scene), *ARGS]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("radiance run: error:") and message in err[0], err
        assert not scene.exists()


@pytest.mark.slow
@pytest.mark.colmap
def test_a_budget_ends_the_fit_and_every_output_comes_from_its_last_checkpoint(tmp_path, capsys):
    photos, scene = tmp_path / "photos", tmp_path / "scene"
    small_beer(photos, range(0, 16, 2))
    # 50 epochs of 7 x ~18 x 32 rays in 64-ray steps, but 0.03 s of training: the budget ends the first epoch.
    run = ["run", str(photos), "--out", str(scene), "--matcher", "sequential", "--preset", "tiny", "--epochs", "50",
           "--budget", "0.0005", "--res", "32", "--batch-rays", "64", "--frames", "4", "--no-progress"]
    assert main(run) == 0
    err = capsys.readouterr().err
    assert stages(err) == dict.fromkeys(ALL, "running")
    plan = re.search(r"plan: 7 training images of 8 at \d+x\d+ px, [\d,]+ rays per epoch, 50 epochs: about "
                     r"\d+ (s|min) of training at an expected [\d.]+k rays/s \(these cores' sgemm \d+ GFLOP/s; "
                     r"grid\+background trained at [\d.]+k where it ran at [\d.]+\); the 0.0005-minute budget "
                     r"stops it first", err)
    assert plan, err
    records = json.loads((scene / "run_grid" / "metrics.json").read_text())
    assert records[-1]["epoch"] == 1 and records[-1]["epoch_fraction"] < 1
    assert sorted(p.name for p in (scene / "run_grid" / "ckpt").iterdir()) == ["epoch_001.npz"]
    assert json.loads((scene / "run_grid" / "render" / "test" / "index.json").read_text())["epoch"] == 1
    for name in ("orbit.gif", "orbit.mp4"):
        assert (scene / "run_grid" / "render" / name).stat().st_size > 0
    assert f"{records[-1]['psnr']:.2f} dB" in (scene / "report.html").read_text()
    assert main(run) == 0  # the stopped fit is its stage's output: nothing runs again
    assert stages(capsys.readouterr().err) == dict.fromkeys(ALL, "up to date")
