"""``radiance run``'s bookkeeping without running a stage: what run_state.json records, how an older one
reads, when a fit resumes, and which run folders it may clear."""

from __future__ import annotations

import json

import pytest

from radiance.config import RunConfig
from radiance.errors import InputError
from radiance.pipeline import RunOptions, Stage, State, as_settings, fit_plan, fit_stage
from radiance.poses import PosesOptions
from radiance.stages import clear_run


@pytest.fixture
def scene(tmp_path):
    """SCENE with a fit of 2 epochs in run_grid/ (a config.json and two checkpoint files)."""
    run = tmp_path / "scene" / "run_grid"
    (run / "ckpt").mkdir(parents=True)
    cfg = RunConfig.tiny()
    cfg.data = str((tmp_path / "scene").resolve())
    cfg.save(run / "config.json")
    for epoch in (1, 2):
        (run / "ckpt" / f"epoch_{epoch:03d}.npz").write_bytes(b"")
    return tmp_path / "scene"


def options(scene, epochs: int) -> tuple[RunOptions, RunConfig]:
    cfg = RunConfig.tiny()
    cfg.data, cfg.fit.epochs = str(scene.resolve()), epochs
    return RunOptions(scene / "photos", scene, PosesOptions(), cfg), cfg


def test_settings_survive_the_json_round_trip(scene):
    o, cfg = options(scene, 2)
    stage = fit_stage(o, Stage("poses", {}, (), ()), cfg)
    assert stage.settings["fit"]["upsample_epochs"] == [2.0]  # tuples recorded as JSON lists
    State(scene).mark(stage, done=True)
    assert State(scene).matches(stage)
    assert json.loads((scene / "run_state.json").read_text())["fit"]["settings"]["fit"]["epochs"] == 2


def test_a_run_state_of_command_lines_reads_as_out_of_date(scene):
    old = {"poses": {"argv": ["poses", "photos", "--out", str(scene)], "done": True},
           "fit": {"argv": ["fit", str(scene), "--out", str(scene / "run_grid"), "--epochs", "2"], "done": True}}
    (scene / "run_state.json").write_text(json.dumps(old))
    o, cfg = options(scene, 3)
    stage = fit_stage(o, Stage("poses", {}, (), ()), cfg)
    state = State(scene)
    assert not state.matches(Stage("poses", as_settings({"photos": "photos"}), (), ()))
    assert fit_plan(stage, state, o, cfg) == "fresh"  # no recorded settings to resume under


def test_a_longer_fit_resumes_and_any_other_change_fits_afresh(scene):
    o, cfg = options(scene, 2)
    state = State(scene)
    state.mark(fit_stage(o, Stage("poses", {}, (), ()), cfg), done=True)
    longer, cfg3 = options(scene, 3)
    assert fit_plan(fit_stage(longer, Stage("poses", {}, (), ()), cfg3), state, longer, cfg3) == "resume"
    shorter, cfg1 = options(scene, 1)  # fewer epochs than the checkpoints: start over
    assert fit_plan(fit_stage(shorter, Stage("poses", {}, (), ()), cfg1), state, shorter, cfg1) == "fresh"
    cfg3.fit.batch_rays = 256
    assert fit_plan(fit_stage(longer, Stage("poses", {}, (), ()), cfg3), state, longer, cfg3) == "fresh"


def test_only_a_run_of_the_scene_or_an_empty_folder_is_cleared(scene, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    with pytest.raises(InputError, match="did not write"):
        clear_run(mine, str(scene), "radiance run")
    assert (mine / "notes.txt").read_text() == "keep"
    other = RunConfig.tiny()
    other.data = str(tmp_path / "elsewhere")
    other.save(mine / "config.json")  # a run, but of another dataset
    with pytest.raises(InputError, match="did not write"):
        clear_run(mine, str(scene), "radiance run")
    clear_run(scene / "run_grid", str(scene), "radiance run")
    assert not (scene / "run_grid").exists()
    (tmp_path / "empty").mkdir()
    clear_run(tmp_path / "empty", str(scene), "radiance run")
    assert not (tmp_path / "empty").exists()
