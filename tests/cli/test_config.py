"""RunConfig: JSON round trip and presets."""

from radiance.config import AUTO_GRID_RES_MAX, RunConfig


def test_json_round_trip_keeps_every_setting():
    cfg = RunConfig.tiny()
    cfg.data, cfg.fit.seed, cfg.fit.upsample_epochs, cfg.holdout_every = "/data/x", 7, (0.5, 1.5), 4
    again = RunConfig.from_json(cfg.to_json())
    assert again == cfg
    assert isinstance(again.fit.upsample_epochs, tuple)


def test_a_config_saved_before_the_entropy_term_resumes_without_it():
    import json

    raw = json.loads(RunConfig.default().to_json())
    del raw["fit"]["entropy_weight"]
    assert RunConfig.from_json(json.dumps(raw)).fit.entropy_weight == 0.0
    assert RunConfig.from_json(RunConfig.default().to_json()).fit.entropy_weight == -1.0  # auto, as saved


def test_presets_differ_in_size():
    assert RunConfig.default().field.grid_res == 0  # automatic: from the photos' pixel footprint (fit.auto_grid_res)
    assert 0 < RunConfig.tiny().field.grid_res < AUTO_GRID_RES_MAX


def test_distortion_and_entropy_weights_are_on_by_default_only_with_a_background_grid():
    from dataclasses import replace
    from types import SimpleNamespace

    from radiance.config import AUTO_DISTORTION, AUTO_ENTROPY
    from radiance.train.fit import resolve_config

    cfg = RunConfig.default()
    cfg = replace(cfg, field=replace(cfg.field, grid_res=32, grid_res_start=16))
    photos = SimpleNamespace(background=None, frame=None, bounds=None)  # a real place: background grid
    synth = SimpleNamespace(background=[1.0, 1.0, 1.0], frame=None, bounds=None)  # known backdrop: box only
    forward = SimpleNamespace(background=None, frame=SimpleNamespace(forward_facing=True), bounds=[[1.0, 9.0]])
    weights = lambda c, d: (resolve_config(c, d).fit.distortion_weight, resolve_config(c, d).fit.entropy_weight)
    assert weights(cfg, photos) == (AUTO_DISTORTION, AUTO_ENTROPY)
    assert weights(cfg, synth) == (0.0, 0.0)
    assert weights(cfg, forward) == (0.0, 0.0)  # NDC: no background grid
    bounded = replace(cfg, field=replace(cfg.field, outer_res=0))
    assert weights(bounded, photos) == (0.0, 0.0)
    chosen = replace(cfg, fit=replace(cfg.fit, distortion_weight=0.05, entropy_weight=0.0))
    assert weights(chosen, photos) == (0.05, 0.0)
