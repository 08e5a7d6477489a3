"""RunConfig: JSON round trip and presets."""

from radiance.config import RunConfig


def test_json_round_trip_keeps_every_setting():
    cfg = RunConfig.tiny()
    cfg.data, cfg.fit.seed, cfg.fit.upsample_epochs, cfg.holdout_every = "/data/x", 7, (0.5, 1.5), 4
    again = RunConfig.from_json(cfg.to_json())
    assert again == cfg
    assert isinstance(again.fit.upsample_epochs, tuple)


def test_presets_differ_in_size():
    assert RunConfig.tiny().field.grid_res < RunConfig.default().field.grid_res
