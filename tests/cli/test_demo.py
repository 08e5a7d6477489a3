"""``radiance demo``: its own arguments are checked first, in its own words, and it never deletes a run
folder it did not write."""

from __future__ import annotations

import json

import pytest

from radiance.cli import main


@pytest.fixture
def demo_with_notes(tmp_path):
    """OUT/run/ holding a user's file (no run of OUT/data)."""
    out = tmp_path / "demo"
    (out / "run").mkdir(parents=True)
    (out / "run" / "notes.txt").write_text("mine")
    return out


@pytest.mark.parametrize("argv,message", [
    (["--epochs", "-1"], "--epochs: must be a positive integer, got -1"),
    (["--views", "0"], "--views: must be a positive integer"),
    (["--res", "0"], "--res: must be a positive integer"),
    (["--res", "4"], "--res must be at least 8"),
    (["--scene", "nosuchscene"], "unknown scene"),
])
def test_bad_arguments_fail_first_in_demos_words(argv, message, demo_with_notes, capsys):
    assert main(["demo", "--out", str(demo_with_notes), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("radiance demo: error: ") and message in err[0], err
    assert "radiance fit" not in err[0]
    assert (demo_with_notes / "run" / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in demo_with_notes.iterdir()) == ["run"]  # nothing synthesized


def test_a_run_folder_it_did_not_write_is_left_alone(demo_with_notes, capsys):
    assert main(["demo", "--out", str(demo_with_notes), "--epochs", "1", "--views", "4", "--res", "16"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did not write" in err[0] and str(demo_with_notes / "run") in err[0], err
    assert (demo_with_notes / "run" / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in demo_with_notes.iterdir()) == ["run"]


@pytest.mark.slow
def test_demo_runs_and_replaces_its_own_earlier_run(tmp_path, capsys):
    out = tmp_path / "demo"
    argv = ["demo", "--out", str(out), "--epochs", "1", "--views", "4", "--res", "16"]
    assert main(argv) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1] == f"orbit GIF: {out / 'run' / 'render' / 'orbit.gif'}"
    config = json.loads((out / "run" / "config.json").read_text())
    assert config["data"] == str((out / "data").resolve()) and config["field"]["grid_res"] == 96
    (out / "run" / "stale.txt").write_text("from the first demo's run")
    assert main(argv) == 0  # its own run of OUT/data: fitted afresh
    assert not (out / "run" / "stale.txt").exists() and (out / "run" / "render" / "orbit.gif").is_file()
    assert [r["epoch"] for r in json.loads((out / "run" / "metrics.json").read_text())] == [1]
