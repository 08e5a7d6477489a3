"""``radiance export`` refuses bad input in one line (exit 2) before it opens the run or writes anything."""

from __future__ import annotations

import pytest

from radiance.cli import main


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("radiance export: error: "), err
    return err[0]


def test_nothing_to_export(capsys, tmp_path):
    assert main(["export", str(tmp_path)]) == 2
    assert "give at least one of --mesh, --points" in one_error_line(capsys)


@pytest.mark.parametrize("make,message", [
    (lambda p: p / "missing", "is missing: give the folder that `radiance fit --out` wrote"),
    (lambda p: p, "is not a run folder (no config.json)"),
])
def test_a_bad_run_folder(capsys, tmp_path, make, message):
    assert main(["export", str(make(tmp_path)), "--mesh", str(tmp_path / "m.ply")]) == 2
    assert message in one_error_line(capsys)
    assert not (tmp_path / "m.ply").exists()


@pytest.mark.parametrize("flag,name,message", [
    ("--mesh", "m.stl", "unknown extension '.stl'; use .ply, .obj, .glb"),
    ("--points", "p.obj", "unknown extension '.obj'; use .ply"),
    ("--transforms", "t.txt", "unknown extension '.txt'; use .json"),
])
def test_unknown_extensions(capsys, tmp_path, flag, name, message):
    assert main(["export", str(tmp_path), flag, str(tmp_path / name)]) == 2
    assert message in one_error_line(capsys)


def test_a_users_file_or_folder_is_left_alone(capsys, tmp_path):
    mine = tmp_path / "scan.ply"
    mine.write_bytes(b"ply\nformat ascii 1.0\ncomment my own scan\n")
    assert main(["export", str(tmp_path), "--mesh", str(mine)]) == 2
    assert "exists and was not written by radiance export" in one_error_line(capsys)
    assert mine.read_bytes() == b"ply\nformat ascii 1.0\ncomment my own scan\n"
    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "cameras.txt").write_text("# my calibration\n")
    assert main(["export", str(tmp_path), "--colmap", str(tmp_path / "model")]) == 2
    assert "holds files radiance export did not write" in one_error_line(capsys)


def test_one_path_for_two_outputs(capsys, tmp_path):
    assert main(["export", str(tmp_path), "--mesh", str(tmp_path / "a.ply"), "--points", str(tmp_path / "a.ply")]) == 2
    assert "--mesh and --points both name" in one_error_line(capsys)


@pytest.mark.parametrize("argv,message", [
    (["--min-component", "2"], "--min-component: must be a fraction between 0 and 1"),
    (["--level", "0"], "--level: must be a positive number"),
    (["--mesh-res", "2"], "--mesh-res: must be at least 4"),
])
def test_bad_numbers(capsys, tmp_path, argv, message):
    assert main(["export", str(tmp_path), "--mesh", str(tmp_path / "m.ply"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
