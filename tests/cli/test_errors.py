"""How every command fails: one line on stderr and exit 2 for bad input (checked before anything is
written), exit 1 for a failed stage, 130 / 143 when interrupted, the traceback with --debug."""

from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from radiance import cli
from radiance.cli import main
from radiance.errors import Interrupted, StageError


def unwritable() -> Path | None:
    """A folder this process cannot write into even as root (/sys), or None where there is none."""
    try:
        fd, name = tempfile.mkstemp(dir="/sys")
    except OSError:
        return Path("/sys")
    Path(name).unlink()
    return None


def one_error_line(capsys, command: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"radiance {command}: error: "), err
    return err[0]


@pytest.mark.parametrize("argv,message", [
    (["fit", "DATA", "--out", "OUT", "--epochs", "0"], "--epochs: must be a positive integer, got 0"),
    (["fit", "DATA", "--out", "OUT", "--batch-rays", "0"], "--batch-rays: must be a positive integer"),
    (["fit", "DATA", "--out", "OUT", "--seed", "-1"], "--seed: must be a whole number >= 0"),
    (["fit", "DATA", "--out", "OUT", "--tv", "-1"], "--tv: must be a number >= 0"),
    (["fit", "DATA", "--out", "OUT", "--budget", "inf"], "--budget: must be a positive number"),
    (["fit", "DATA", "--out", "OUT", "--model", "voxels"], "invalid choice: 'voxels'"),
    (["run", "DATA", "--out", "OUT", "--frames", "0"], "--frames: must be a positive integer"),
    (["run", "DATA", "--out", "OUT", "--res", "32", "--downscale", "2"], "--res or --downscale"),
    (["synth", "table", "OUT", "--res", "-5"], "--res: must be a positive integer"),
    (["compare", "DATA", "--out", "OUT", "--eval-every", "0"], "--eval-every: must be a positive integer"),
    (["compare", "DATA", "--out", "OUT", "--models", "grid", "--nerf-layers", "2"], "applies to --model nerf"),
])
def test_bad_values_are_one_line_exit_2_and_write_nothing(argv, message, tmp_path, capsys):
    (tmp_path / "DATA").mkdir()
    argv = [str(tmp_path / a) if a in ("DATA", "OUT") else a for a in argv]
    assert main(argv) == 2
    line = one_error_line(capsys, argv[0])
    assert message in line and "usage:" not in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["DATA"]


@pytest.mark.slow
def test_fit_into_a_folder_root_cannot_write_is_refused_before_the_fit(data, capsys):
    folder = unwritable()
    if folder is None:
        pytest.skip("no folder here refuses root's writes")
    out = folder / "radiance_run"
    assert main(["fit", str(data), "--out", str(out), "--preset", "tiny", "--no-progress"]) == 2
    line = one_error_line(capsys, "fit")
    assert "cannot write" in line and str(out) in line and "--out" in line


def test_render_names_the_run_folder_not_an_out_flag(tmp_path, capsys):
    file = tmp_path / "run.txt"
    file.write_text("not a run")
    assert main(["render", str(file)]) == 2
    line = one_error_line(capsys, "render")
    assert "is a file" in line and "run folder" in line and "--out" not in line
    folder = unwritable()
    if folder is not None:
        assert main(["render", str(folder / "kernel")]) == 2
        line = one_error_line(capsys, "render")
        assert "cannot write" in line and "copy" in line and "--out" not in line


def test_poses_and_compare_check_their_folder_with_a_probe_file(tmp_path, capsys):
    folder = unwritable()
    if folder is None:
        pytest.skip("no folder here refuses root's writes")
    (tmp_path / "photos").mkdir()
    assert main(["poses", str(tmp_path / "photos"), "--out", str(folder / "scene")]) == 2
    assert "cannot write" in one_error_line(capsys, "poses")
    assert main(["compare", str(tmp_path), "--out", str(folder / "cmp")]) == 2
    assert "cannot write" in one_error_line(capsys, "compare")


def failing(exc: BaseException):
    def command(args):
        raise exc
    return command


def test_a_failed_stage_is_one_line_exit_1_and_debug_shows_the_chain(monkeypatch, capsys):
    try:
        try:
            raise OSError(5, "Input/output error")
        except OSError as cause:
            raise StageError("poses: COLMAP's mapper crashed; its log is in SCENE/colmap/log.txt") from cause
    except StageError as exc:
        error = exc
    monkeypatch.setitem(cli.COMMANDS, "info", (cli.COMMANDS["info"][0], failing(error)))
    assert main(["info"]) == 1
    line = one_error_line(capsys, "info")
    assert "mapper crashed" in line and "--debug" in line
    assert main(["--debug", "info"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "Input/output error" in err and "mapper crashed" in err
    assert main(["info", "--debug"]) == 1  # after the command, too
    assert "Traceback" in capsys.readouterr().err


@pytest.mark.parametrize("signum,status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_exits_with_the_shells_status(signum, status, monkeypatch, capsys):
    monkeypatch.setitem(cli.COMMANDS, "info", (cli.COMMANDS["info"][0], failing(Interrupted(signum))))
    assert main(["info"]) == status
    assert capsys.readouterr().err.strip() == "radiance info: interrupted"


@pytest.mark.slow
def test_ctrl_c_during_synth_is_one_line_and_130(tmp_path):
    # enough views that the signal lands while rendering (64 views at 64 px could finish before it arrived)
    cmd = [sys.executable, "-m", "radiance.cli", "synth", "table", str(tmp_path / "ds"), "--views", "400",
           "--res", "128"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    seen = ""
    while "synth table" not in seen and proc.poll() is None:  # tqdm's first line: rendering has begun
        seen += proc.stderr.read(1)
    proc.send_signal(signal.SIGINT)
    rest = proc.communicate(timeout=120)[1]
    assert proc.returncode == 130
    assert (seen + rest).strip().splitlines()[-1].endswith("radiance synth: interrupted")
    assert not (tmp_path / "ds").exists() and list(tmp_path.iterdir()) == []  # the temporary folder went too
