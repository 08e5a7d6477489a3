"""RunConfig: JSON round trip and presets."""

from radiance.config import AUTO_GRID_RES_MAX, RunConfig


def test_json_round_trip_keeps_every_setting():
    cfg = RunConfig.tiny()
    cfg.data, cfg.fit.seed, cfg.fit.upsample_epochs, cfg.holdout_every = "/data/x", 7, (0.5, 1.5), 4
    again = RunConfig.from_json(cfg.to_json())
    assert again == cfg
    assert isinstance(again.fit.upsample_epochs, tuple)


def test_presets_differ_in_size():
    assert RunConfig.default().field.grid_res == 0  # automatic: from the photos' pixel footprint (fit.auto_grid_res)
    assert 0 < RunConfig.tiny().field.grid_res < AUTO_GRID_RES_MAX
