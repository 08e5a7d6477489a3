"""RunConfig: JSON round trip, presets, old config.json files, and the flags built from its metadata."""

import dataclasses
import json

import numpy as np
import pytest

from radiance import cli
from radiance.cli.flags import help_text, preset_config, setting_flags, shown
from radiance.config import (AUTO_GRID_RES_MAX, FieldConfig, FitConfig, FrameConfig, NerfConfig, RenderConfig,
                             RunConfig)
from radiance.errors import InputError
from radiance.settings import flag_of


def test_json_round_trip_keeps_every_setting():
    cfg = RunConfig.tiny()
    cfg.data, cfg.fit.seed, cfg.fit.upsample_epochs, cfg.holdout_every = "/data/x", 7, (0.5, 1.5), 4
    again = RunConfig.from_json(cfg.to_json())
    assert again == cfg
    assert isinstance(again.fit.upsample_epochs, tuple)


def test_a_config_saved_before_a_setting_resumes_as_its_run_was_fitted():
    import json

    raw = json.loads(RunConfig.default().to_json())
    del raw["fit"]["entropy_weight"]
    assert RunConfig.from_json(json.dumps(raw)).fit.entropy_weight == 0.0
    assert RunConfig.from_json(RunConfig.default().to_json()).fit.entropy_weight == -1.0  # auto, as saved
    del raw["field"]["outer_detail"]  # nor a background detail grid
    assert RunConfig.from_json(json.dumps(raw)).field.outer_detail == 0
    del raw["fit"]["entropy_epochs"]  # its entropy term started at entropy_start of the run alone
    assert RunConfig.from_json(json.dumps(raw)).fit.entropy_epochs >= 1e6


def test_presets_differ_in_size():
    assert RunConfig.default().field.grid_res == 0  # automatic: from the photos' pixel footprint (fit.auto_grid_res)
    assert 0 < RunConfig.tiny().field.grid_res < AUTO_GRID_RES_MAX


def test_distortion_and_entropy_weights_are_on_by_default_only_with_a_background_grid():
    from dataclasses import replace
    from types import SimpleNamespace

    from radiance.config import AUTO_DISTORTION, AUTO_ENTROPY
    from radiance.train.registry import resolve_config

    cfg = RunConfig.default()
    cfg = replace(cfg, field=replace(cfg.field, grid_res=32, grid_res_start=16))
    photos = SimpleNamespace(background=None, frame=None, bounds=None, cameras=photo_cameras(100))  # a real
    # place: background grid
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


def photo_cameras(long_side: int) -> list:
    """Four cameras of long_side x 3/4 long_side pixels around the origin."""
    from radiance.camera import Camera, look_at

    return [Camera(look_at(4.0 * np.array([np.cos(a), np.sin(a), 0.5]), [0, 0, 0]), long_side, long_side,
                   long_side / 2, long_side * 3 / 8, long_side, long_side * 3 // 4) for a in (0, 1, 2, 3)]


def test_the_background_grid_is_finer_for_large_photos_and_absent_for_a_known_background():
    from dataclasses import replace
    from types import SimpleNamespace

    from radiance.train.grid_model import outer_resolution

    cfg = RunConfig.default()
    scene = lambda px, background=None: SimpleNamespace(background=background, cameras=photo_cameras(px))  # noqa: E731
    assert [outer_resolution(cfg, scene(px)) for px in (100, 158, 200, 201, 500, 4000)] == [64, 64, 64, 96, 96, 96]
    assert outer_resolution(cfg, scene(500, background=[1.0, 1.0, 1.0])) == 0
    assert outer_resolution(replace(cfg, field=replace(cfg.field, outer_res=32)), scene(500)) == 32  # as asked


def test_the_background_detail_grid_follows_the_photos_size_and_is_resolved_and_saved():
    from dataclasses import replace
    from types import SimpleNamespace

    from radiance.train.registry import resolve_config

    cfg = RunConfig.default()
    cfg = replace(cfg, field=replace(cfg.field, grid_res=32, grid_res_start=16))
    detail = lambda c, px: resolve_config(c, SimpleNamespace(background=None, frame=None, bounds=None,
                                                             cameras=photo_cameras(px))).field.outer_detail
    assert [detail(cfg, px) for px in (32, 100, 124, 125, 158, 175, 500, 4000)] == [128, 128, 128, 192, 192, 256,
                                                                                   256, 256]
    assert detail(replace(cfg, field=replace(cfg.field, outer_res=32)), 500) == 256  # the photos' size decides
    assert detail(replace(cfg, field=replace(cfg.field, outer_res=160)), 500) == 320  # twice the background's
    assert detail(replace(cfg, field=replace(cfg.field, outer_res=0)), 500) == 0  # no background grid
    with pytest.raises(InputError, match="--outer-res"):
        detail(replace(cfg, field=replace(cfg.field, outer_res=0, outer_detail=128)), 500)
    assert detail(replace(cfg, field=replace(cfg.field, outer_detail=96)), 100) == 96  # as asked
    synth = SimpleNamespace(background=[1.0, 1.0, 1.0], frame=None, bounds=None, cameras=photo_cameras(500))
    assert resolve_config(cfg, synth).field.outer_detail == 0
    resolved = resolve_config(cfg, SimpleNamespace(background=None, frame=None, bounds=None,
                                                   cameras=photo_cameras(500)))
    assert RunConfig.from_json(resolved.to_json()).field.outer_detail == 256


# ---------------------------------------------------------------- flags from the dataclasses' metadata

def fit_args(*argv):
    return cli.build_parser().parse_args(["fit", "DATA", "--out", "RUN", *argv])


def test_every_field_has_a_flag_or_is_explicitly_internal():
    for cls in (RunConfig, FieldConfig, FitConfig, NerfConfig, RenderConfig, FrameConfig):
        for f in dataclasses.fields(cls):
            sub_config = dataclasses.is_dataclass(f.default_factory)
            assert sub_config or flag_of(f) is not None or f.metadata.get("internal") is True, (cls, f.name)
            assert not (flag_of(f) and f.metadata.get("internal")), (cls, f.name)


def test_flags_are_distinct_and_cover_the_settings_fit_always_had():
    names = [s.name for s in setting_flags()]
    assert len(names) == len(set(names))
    assert {"--epochs", "--batch-rays", "--tv", "--distortion", "--entropy", "--grid-res", "--outer-res", "--ndc",
            "--budget", "--eval-every", "--exposure", "--background", "--seed", "--downscale", "--holdout-every",
            "--masks", "--device", "--model", "--center", "--radius", "--up", "--nerf-layers", "--nerf-width",
            "--nerf-skip", "--nerf-lr", "--pos-freqs", "--dir-freqs", "--dir-width", "--coarse-samples",
            "--fine-samples"} <= set(names)


@pytest.mark.parametrize("model", ["grid", "nerf"])
def test_no_flags_give_the_dataclass_defaults(model):
    cfg = cli.fit_config(fit_args("--model", model))
    expected = RunConfig.default(model)
    expected.data = cfg.data
    assert cfg == expected


def test_each_flag_given_its_default_changes_nothing_and_help_names_the_default():
    for s in setting_flags():
        model = s.flag.model or "grid"
        default = s.default(model)
        text = help_text(s)
        assert text.startswith(s.flag.help) and "(default " in text, s.name
        if s.flag.default_text is not None or isinstance(default, bool):
            continue  # an automatic value (-1, None), or a switch that only turns a setting on
        assert f"(default {shown(default)}" in text, (s.name, text)
        cfg = cli.fit_config(fit_args("--model", model, f"{s.name}={shown(default)}"))
        expected = RunConfig.default(model)
        expected.data = cfg.data
        assert cfg == expected, s.name


def test_a_flag_lands_in_its_field_for_fit_and_run_alike():
    argv = ["--tv", "0.5", "--batch-rays", "100", "--holdout-every", "3", "--exposure", "--ndc", "off",
            "--center=-1,0,2", "--budget", "1.5"]
    fit = cli.fit_config(fit_args(*argv))
    run = cli.build_parser().parse_args(["run", "PHOTOS", "--out", "SCENE", *argv])
    assert preset_config(run) == dataclasses.replace(fit, data="")
    assert (fit.fit.tv_weight, fit.fit.batch_rays, fit.holdout_every, fit.fit.exposure, fit.field.ndc) == \
        (0.5, 100, 3, True, "off")
    assert (fit.frame.center, fit.fit.budget_minutes) == ((-1.0, 0.0, 2.0), 1.5)


def test_model_only_flags_are_refused_for_the_other_model():
    with pytest.raises(InputError, match="--nerf-layers applies to --model nerf only"):
        cli.fit_config(fit_args("--nerf-layers", "2"))
    with pytest.raises(InputError, match="--grid-res applies to --model grid only"):
        cli.fit_config(fit_args("--model", "nerf", "--grid-res", "8"))


def test_resume_takes_only_the_flags_marked_for_it(tmp_path):
    cfg = RunConfig.tiny()
    cfg.data = str(tmp_path / "data")
    cfg.save(tmp_path / "config.json")
    resume = ["fit", "--resume", str(tmp_path)]
    again = cli.fit_config(cli.build_parser().parse_args([*resume, "--epochs", "9", "--budget", "2"]))
    assert (again.fit.epochs, again.fit.budget_minutes, again.data) == (9, 2.0, cfg.data)
    assert cli.fit_config(cli.build_parser().parse_args([*resume, "--tv", "0"])) == cfg  # the same value: no change
    for flag, value in (("--tv", "0.5"), ("--model", "nerf"), ("--radius", "2")):
        with pytest.raises(InputError, match=f"{flag} cannot change on --resume"):
            cli.fit_config(cli.build_parser().parse_args([*resume, flag, value]))


def test_an_old_config_json_with_missing_keys_loads(tmp_path):
    # As an early version wrote it: no masks, no frame section, fit without entropy/eval/exposure/budget,
    # field without outer_res/ndc, lists where tuples are now.
    old = """{"data": "/data/table", "device": "cpu", "model": "grid", "downscale": 2, "holdout_every": null,
      "field": {"grid_res": 48, "grid_res_start": 24, "features": 12, "hidden": 32, "layers": 2,
                "view_freqs": 4, "alpha_init": 0.004},
      "fit": {"epochs": 5, "batch_rays": 4096, "lr_grid": 0.1, "lr_mlp": 0.001, "lr_decay": 0.1, "tv_weight": 0.0,
              "upsample_epochs": [0.25, 0.5], "step_ratio": 0.5, "weight_threshold": 0.001,
              "occupancy_threshold": 0.001, "occupancy_every": 16, "occupancy_start": 0.1, "background": "auto",
              "seed": 0},
      "render": {"chunk_rays": 32768, "orbit": true, "orbit_frames": 120}}"""
    (tmp_path / "config.json").write_text(old)
    cfg = RunConfig.load(tmp_path / "config.json")
    assert (cfg.data, cfg.downscale, cfg.field.grid_res, cfg.fit.epochs) == ("/data/table", 2, 48, 5)
    assert cfg.fit.entropy_weight == 0.0  # the run had no entropy term
    assert cfg.fit.upsample_epochs == (0.25, 0.5) and cfg.fit.distortion_weight == FitConfig().distortion_weight
    assert (cfg.field.outer_res, cfg.field.ndc, cfg.masks, cfg.frame) == (-1, "auto", None, FrameConfig())
    assert cfg.render.orbit_res == 0 and cfg.fit.exposure is False


def test_a_config_json_with_an_unknown_key_is_one_line_error(tmp_path):
    raw = json.loads(RunConfig.default().to_json())
    raw["fit"]["warp_factor"] = 9
    (tmp_path / "config.json").write_text(json.dumps(raw))
    with pytest.raises(InputError, match="not a valid run config"):
        RunConfig.load(tmp_path / "config.json")
