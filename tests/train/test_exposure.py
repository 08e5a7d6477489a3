"""--exposure: photos whose brightness drifts are explained by a per-photo scale, not baked into the field."""

from __future__ import annotations

import json

import numpy as np
import PIL.Image
import pytest

from radiance.cli import main

pytestmark = pytest.mark.slow  # synthesizes and fits

SYNTH = ["--views", "12", "--test-views", "3", "--res", "32", "--spp", "16", "--seed", "5"]


def drift(folder, gains, held_out_gain):
    """Scale each training photo's sRGB values by its gain, and the held-out ones by held_out_gain."""
    manifest = json.loads((folder / "manifest.json").read_text())
    pairs = list(zip(manifest["train"], gains)) + [(name, held_out_gain) for name in manifest["test"]]
    for name, gain in pairs:
        path = next(p for p in (folder / "images").iterdir() if p.stem == name or p.name == name)
        img = np.asarray(PIL.Image.open(path).convert("RGB"), dtype=np.float32)
        PIL.Image.fromarray(np.clip(img * gain, 0, 255).round().astype(np.uint8)).save(path)


def test_exposure_correction_recovers_drifting_photos(tmp_path):
    data = tmp_path / "table"
    assert main(["synth", "table", str(data), *SYNTH]) == 0
    # every other photo 30% darker; held-out views at the photos' average (geometric mean) exposure, the
    # one a correction centred on the mean log-scale renders them at
    gains = np.where(np.arange(12) % 2 == 0, 0.7, 1.0)
    drift(data, gains, float(np.exp(np.log(gains).mean())))
    common = ["--preset", "tiny", "--no-progress", "--epochs", "5"]
    assert main(["fit", str(data), "--out", str(tmp_path / "plain"), *common]) == 0
    assert main(["fit", str(data), "--out", str(tmp_path / "exposed"), *common, "--exposure"]) == 0
    plain = json.loads((tmp_path / "plain" / "metrics.json").read_text())[-1]
    exposed = json.loads((tmp_path / "exposed" / "metrics.json").read_text())[-1]
    # the drift is explained: half the training error (measured 0.031 -> 0.015); held-out views, rendered
    # without a correction, lose nothing (18.20 vs 18.22 dB: this tiny field's capacity is the limit there)
    assert exposed["loss"] < 0.6 * plain["loss"], (plain, exposed)
    assert exposed["psnr"] > plain["psnr"] - 0.3, (plain, exposed)
    ckpt = np.load(tmp_path / "exposed" / "ckpt" / "epoch_005.npz", allow_pickle=False)
    log_scale = ckpt["exposure"].reshape(12, 2, 3)[:, 0].mean(axis=1)
    dark, bright = log_scale[gains < 1].mean(), log_scale[gains == 1].mean()
    assert dark < bright - 0.1  # the darkened photos got the smaller scales
