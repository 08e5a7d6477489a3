"""The box follows the object: after the coarse stage a world box without a background grid shrinks to the
occupied cells (with a margin), the field keeps its density unit, the checkpoint records the box, and a
restored run renders with that box, not one found again from the scene."""

from __future__ import annotations

import json
import shutil

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from radiance.cli import main
from radiance.config import FieldConfig
from radiance.field.grid import VoxelField
from radiance.metrics import psnr
from radiance.render.image import render_image
from radiance.train.checkpoint import load_checkpoint
from radiance.train.checkpoint_files import checkpoint_path
from radiance.train import grid_model
from radiance.train.grid_model import SHRINK_MARGIN, shrunk_box
from radiance.train.records import read_metrics
from radiance.train.run import load_run, open_run


def blob_field():
    """A 32^3 field over [-1, 1]^3 whose density is high only in cells of x, y, z in [0, 0.5] (world)."""
    field = VoxelField(FieldConfig(grid_res=64, grid_res_start=32), -np.ones(3), np.ones(3))
    params = field.initial_params()
    density = np.zeros((32, 32, 32, 1), np.float32)
    density[16:24, 16:24, 16:24] = 20.0  # cells [16, 24) span [0, 0.5) on each axis
    feats = np.random.default_rng(0).random((32, 32, 32, field.cfg.features), dtype=np.float32)
    params.update(density=mi.TensorXf(density), features=mi.TensorXf(feats))
    return field, params


def test_shrunk_box_holds_the_occupied_cells_with_a_margin():
    field, params = blob_field()
    lo, hi = shrunk_box(field, params)
    pad = SHRINK_MARGIN * 0.5 + 2 * (2 / 32)
    assert np.allclose(lo, 0.0 - pad) and np.allclose(hi, 0.5 + pad)
    field_empty, params_empty = blob_field()
    params_empty["density"] = dr.zeros(mi.TensorXf, (32, 32, 32, 1))
    assert shrunk_box(field_empty, params_empty) is None  # nothing occupied: keep the box


def test_upsampled_over_the_shrunk_box_keeps_sigma_and_features_where_they_were():
    field, params = blob_field()
    rng = np.random.default_rng(1)
    lo, hi = shrunk_box(field, params)
    pts = lo + rng.random((500, 3)) * (hi - lo)
    p = mi.Point3f(*(pts.T.astype(np.float32)))
    field.load(params)
    before_sigma = np.asarray(field.sigma(p))
    before_feats = np.stack([np.asarray(v) for v in field.features(p)])
    scale, shift = field.density_scale, field.shift
    new = field.upsampled(params, 64, (lo, hi))
    assert np.allclose(field.box_min, lo) and np.allclose(field.box_max, hi)
    assert (field.density_scale, field.shift) == (scale, shift)
    assert new["density"].shape[:3] == field.shape and max(field.shape) == 64
    params.update(new)
    field.load(params)
    after_feats = np.stack([np.asarray(v) for v in field.features(p)])
    # a 2x finer trilinear resampling of a trilinear field agrees to within the coarse grid's variation
    assert np.mean(np.abs(after_feats - before_feats)) < 0.1
    inside = np.all((pts > 0.05) & (pts < 0.45), axis=1)  # well inside the blob: the same density
    assert np.allclose(np.asarray(field.sigma(p))[inside], before_sigma[inside], rtol=1e-3)


@pytest.mark.slow
def test_fit_records_the_shrunk_box_and_a_restored_run_renders_with_it(data, tmp_path, monkeypatch):
    """With a loose box (the table's own, doubled) the tiny fit (grid 16 -> 32 at epoch 2) shrinks it around
    what its coarse grid holds, recorded in config.json; open_run takes the box from the checkpoint, and its
    render of the held-out views scores the PSNR the fit recorded. Two epochs of 8 photos at 32x32 leave a
    haze of step opacity up to ~0.06 and the object's cells at ~0.1, so the test raises the occupancy level
    to 0.08."""
    monkeypatch.setattr(grid_model, "SHRINK_ALPHA", 0.08)
    loose = tmp_path / "loose"
    shutil.copytree(data, loose)
    manifest = json.loads((loose / "manifest.json").read_text())
    manifest["bbox"] = [[2 * v for v in corner] for corner in manifest["bbox"]]
    (loose / "manifest.json").write_text(json.dumps(manifest))
    out = tmp_path / "run"
    assert main(["fit", str(loose), "--out", str(out), "--preset", "tiny", "--epochs", "3", "--no-progress"]) == 0
    cfg, ds = load_run(out)
    state = load_checkpoint(checkpoint_path(out, 3))
    box_min, box_max = state["geometry.box_min"], state["geometry.box_max"]
    assert np.allclose(load_checkpoint(checkpoint_path(out, 2))["geometry.box_min"], ds.bbox[0])  # coarse
    assert np.all(box_min >= ds.bbox[0]) and np.all(box_max <= ds.bbox[1])
    assert (box_max - box_min).max() <= grid_model.SHRINK_MIN_GAIN * (ds.bbox[1] - ds.bbox[0]).max()
    assert np.allclose(cfg.field.box, [*box_min, *box_max])  # config.json records the box chosen
    restored = open_run(out)
    field = restored.model.field
    assert np.allclose(field.box_min, box_min) and np.allclose(field.box_max, box_max)
    assert field.density_scale == pytest.approx(float(state["geometry.density_scale"]))
    scores = [psnr(render_image(field, ds.cameras[i], restored.background, cfg.render.chunk_rays)[0], ds.images[i])
              for i in ds.test]
    assert np.mean(scores) == pytest.approx(read_metrics(out)[-1].psnr, abs=0.05)
