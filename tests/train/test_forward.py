"""A forward-facing capture (the room behind the table, LLFF-like rig): the NDC grid is chosen by itself,
fits, and renders depth in world units that matches the truth out to the walls."""

from __future__ import annotations

import json

import numpy as np
import OpenEXR
import pytest

from radiance.cli import main
from radiance.data import load_dataset
from radiance.metrics import psnr

pytestmark = pytest.mark.slow  # synthesizes, fits and renders

SYNTH = ["--views", "10", "--test-views", "2", "--res", "32", "--spp", "16", "--seed", "4", "--rig", "forward"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("forward") / "room"
    assert main(["synth", "room", str(out), *SYNTH]) == 0
    return out


def test_forward_capture_fits_in_ndc_and_renders_world_depth(data, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["fit", str(data), "--out", str(run), "--preset", "tiny", "--epochs", "4", "--no-progress"]) == 0
    assert "sampling: normalized device coordinates" in capsys.readouterr().out
    assert json.loads((run / "config.json").read_text())["field"]["ndc"] == "auto"
    ds = load_dataset(data)
    mean = ds.images[ds.train].reshape(-1, 3).mean(axis=0)
    baseline = np.mean([psnr(np.broadcast_to(mean, ds.images[i].shape), ds.images[i]) for i in ds.test])
    records = json.loads((run / "metrics.json").read_text())
    assert records[-1]["psnr"] > baseline + 2, (records[-1]["psnr"], baseline)
    assert main(["render", str(run), "--no-orbit", "--no-progress"]) == 0
    index = json.loads((run / "render" / "test" / "index.json").read_text())
    errors = []
    for row, i in zip(index["views"], ds.test):
        with OpenEXR.File(str(run / "render" / "test" / row["depth_exr"])) as f:
            pred = np.asarray(f.channels()["Y"].pixels)
        with OpenEXR.File(str(data / "depth" / f"{ds.names[i].rsplit('.', 1)[0]}.exr")) as f:
            truth = np.asarray(f.channels()["Y"].pixels)
        both = (pred > 0) & (truth > 0)
        assert both.mean() > 0.5  # the room behind the table is inside the NDC grid: most pixels find a surface
        error = np.abs(pred - truth) / np.maximum(truth, 1e-6)
        # the lower half (floor and objects, near and seen with parallax) within 15%, the whole view within 30%
        # (ten 32-pixel views leave the far wall's depth loose); averaging world distances instead of NDC
        # ones (faint samples near infinity win) gave 49% and 1100% here
        errors.append((np.median(error[both]), np.median(error[16:][both[16:]])))
    assert max(e[0] for e in errors) < 0.3 and max(e[1] for e in errors) < 0.15, errors


def test_ndc_with_a_background_grid_is_refused_in_one_line(data, tmp_path, capsys):
    assert main(["fit", str(data), "--out", str(tmp_path / "r"), "--preset", "tiny", "--ndc", "on",
                 "--outer-res", "16"]) != 0
    err = capsys.readouterr().err
    assert "--outer-res" in err and "Traceback" not in err
    assert not (tmp_path / "r" / "ckpt").exists()
