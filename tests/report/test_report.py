"""`radiance report` on a tiny real run (test_fit's fixtures): sections, numbers, bad input, a real browser."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from browser import chromium, load, needs_browser, screenshot
from radiance.cli import main


class _Page(HTMLParser):
    """Section titles and <img src> of a report page."""

    def __init__(self, text: str):
        super().__init__()
        self.h2, self.images, self.scripts, self._in_h2 = [], [], 0, False
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self._in_h2 |= tag == "h2"
        self.scripts += tag == "script"
        if tag == "img":
            self.images.append(dict(attrs)["src"])

    def handle_endtag(self, tag):
        self._in_h2 &= tag != "h2"

    def handle_data(self, text):
        if self._in_h2:
            self.h2.append(text)


@pytest.fixture(scope="module")
def rendered(run):  # noqa: F811
    assert main(["render", str(run), "--frames", "4", "--no-progress"]) == 0
    return run


@pytest.fixture(scope="module")
def report(rendered, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "page" / "report.html"
    assert main(["report", str(rendered), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def comparison(data, tmp_path_factory):  # noqa: F811
    """radiance compare of both models, a few seconds each (the budget stops them inside the first epoch)."""
    out = tmp_path_factory.mktemp("compare") / "cmp"
    assert main(["compare", str(data), "--out", str(out), "--models", "grid,nerf", "--epochs", "1", "--preset",
                 "tiny", "--budget", "0.05", "--no-progress"]) == 0
    assert main(["report", str(out)]) == 0
    return out


@pytest.mark.slow  # the module's fit and render
def test_report_has_every_section_with_the_runs_own_numbers(rendered, report):
    page = _Page(report.read_text())
    assert page.h2 == ["Summary", "Capture", "Poses", "Training", "Results"]  # no comparison, no COLMAP: left out
    text = report.read_text()
    records = json.loads((rendered / "metrics.json").read_text())
    for r in records:  # a 6-epoch run lists every epoch
        assert f"<td>{r['epoch']}</td><td>{r['psnr']:.2f}</td><td>{r['ssim']:.4f}</td>" in text
    views = json.loads((rendered / "render" / "test" / "index.json").read_text())["views"]
    for v in views:
        assert f"<td>{v['source']}</td><td>{v['psnr']:.2f}</td>" in text
    assert f"{records[-1]['psnr']:.2f} dB after 6 epochs" in text
    config = json.loads((rendered / "config.json").read_text())
    assert f"<td>fit.batch_rays</td><td>{config['fit']['batch_rays']}</td>" in text
    assert "registered" not in text and "reprojection" not in text  # a synth dataset has no COLMAP stage
    assert page.scripts == 0
    for src in page.images:
        assert (report.parent / src).stat().st_size > 0, src
    assert len(page.images) == len(set(page.images)) + 1  # the orbit GIF opens the page and closes Results
    md = report.with_suffix(".md").read_text()
    assert set(re.findall(r"!\[[^]]*\]\(([^)]+)\)", md)) == set(page.images)
    assert [line[3:] for line in md.splitlines() if line.startswith("## ")] == page.h2
    assert not [p for p in report.parent.iterdir() if p.name.startswith(".")]  # no temporary left behind


@pytest.mark.slow  # the module's fit and render
def test_comparison_report_shows_compares_tables_and_figures(comparison):
    page = (comparison / "report.html").read_text()
    assert _Page(page).h2 == ["Summary", "Capture", "Poses", "Training", "Comparison"]  # the runs were never rendered
    summary = json.loads((comparison / "summary.json").read_text())
    for model, r in summary["runs"].items():
        assert f"<td>{model}</td><td>{r['rays_per_s']:.0f}</td>" in page  # summary.md's speed table
        final = json.loads((comparison / model / "metrics.json").read_text())[-1]
        assert f"{final['psnr']:.2f} dB after" in page
    assert summary["reason"] in page
    images = _Page(page).images
    assert {"report_files/compare_psnr_vs_time.png", "report_files/compare_side_by_side.png"} <= set(images)
    assert all((comparison / src).is_file() for src in images)


@pytest.mark.slow  # the module's fit and render
def test_missing_pieces_are_left_out(rendered, tmp_path):
    bare = tmp_path / "bare"
    shutil.copytree(rendered, bare, ignore=shutil.ignore_patterns("render", "ckpt"))  # fitted, never rendered
    config = json.loads((bare / "config.json").read_text())
    config["data"] = str(tmp_path / "moved_away")  # its dataset is gone too
    (bare / "config.json").write_text(json.dumps(config))
    assert main(["report", str(bare)]) == 0
    page = _Page((bare / "report.html").read_text())
    assert page.h2 == ["Summary", "Training"]
    assert page.images == ["report_files/training.png"]
    text = (bare / "report.html").read_text()
    assert ".gif" not in text and "Held-out views" not in text


@pytest.mark.slow  # the module's fit and render
def test_bad_input_is_one_line_and_writes_nothing(rendered, tmp_path, capsys):
    no_metrics = tmp_path / "no_metrics"
    no_metrics.mkdir()
    shutil.copy(rendered / "config.json", no_metrics)
    (tmp_path / "file").write_text("x")
    cases = [([str(tmp_path / "missing")], "does not exist"), ([str(no_metrics)], "no metrics"),
             ([str(tmp_path)], "neither a run folder"),
             ([str(rendered), "--out", str(tmp_path / "file" / "r.html")], "cannot write")]
    for argv, message in cases:
        assert main(["report", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("radiance report: error:") and message in err[0], err
    assert not (no_metrics / "report.html").exists() and not (tmp_path / "report.html").exists()
    assert sorted(p.name for p in no_metrics.iterdir()) == ["config.json"]


def _error_line(capsys) -> str:
    """The one line radiance report printed on stderr."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("radiance report: error:"), err
    return err[0]


@pytest.mark.slow  # the module's fit and render
def test_report_replaces_only_files_it_wrote(rendered, tmp_path, capsys):
    out, md, files = tmp_path / "notes.html", tmp_path / "notes.md", tmp_path / "notes_files"
    command = ["report", str(rendered), "--out", str(out)]
    md.write_text("my notes\n")  # the user's own notes.md beside the page asked for
    assert main(command) == 2
    assert "notes.md exists and was not written by radiance report" in _error_line(capsys)
    assert md.read_text() == "my notes\n" and sorted(p.name for p in tmp_path.iterdir()) == ["notes.md"]
    md.unlink()

    assert main(command) == 0
    capsys.readouterr()
    assert "grid_orbit.gif" in os.listdir(files)
    bare = tmp_path / "bare"  # another run (never rendered) reported over the first report: replaced whole
    shutil.copytree(rendered, bare, ignore=shutil.ignore_patterns("render", "ckpt"))
    assert main(["report", str(bare), "--out", str(out)]) == 0
    capsys.readouterr()
    assert _Page(out.read_text()).h2 == ["Summary", "Capture", "Poses", "Training"]
    assert "## Results" not in md.read_text()
    manifest = json.loads((files / "manifest.json").read_text())
    assert sorted(os.listdir(files)) == sorted(manifest["files"] + ["manifest.json"])
    assert "grid_orbit.gif" not in manifest["files"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bare", "notes.html", "notes.md", "notes_files"]

    before = out.read_text()
    (files / "mine.png").write_bytes(b"not the report's")  # a file of the user's in the image folder
    assert main(command) == 2
    assert "notes_files exists and was not written by radiance report" in _error_line(capsys)
    assert (files / "mine.png").read_bytes() == b"not the report's" and out.read_text() == before


@pytest.mark.slow  # the module's fit and render
def test_user_page_of_the_same_name_is_kept(rendered, tmp_path, capsys):
    out = tmp_path / "index.html"
    out.write_text("<!DOCTYPE html>\n<html><body>my page</body></html>\n")
    assert main(["report", str(rendered), "--out", str(out)]) == 2
    assert "index.html exists and was not written by radiance report" in _error_line(capsys)
    assert "my page" in out.read_text() and sorted(p.name for p in tmp_path.iterdir()) == ["index.html"]


def _can_mount_tmpfs() -> bool:
    """Whether this process may mount a tmpfs in a mount namespace of its own (unshare -rm)."""
    try:
        return subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs tmpfs /mnt"],
                              capture_output=True, timeout=30).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


@pytest.mark.skipif(not _can_mount_tmpfs(), reason="no unshare -rm here (user and mount namespaces) to mount a "
                                                   "tiny disk")
@pytest.mark.slow  # the module's fit and render
def test_full_disk_is_one_line_and_leaves_nothing(rendered, tmp_path):
    # A 32 KiB tmpfs, mounted in a namespace that ends with the command: the first image does not fit.
    disk = tmp_path / "disk"
    disk.mkdir()
    script = 'disk=$1; shift; mount -t tmpfs -o size=32k tmpfs "$disk" && "$@"; echo "exit $?"; ls -A "$disk"'
    report = [sys.executable, "-c", "import sys; from radiance.cli import main; sys.exit(main(sys.argv[1:]))",
              "report", str(rendered), "--out", str(disk / "r.html")]
    done = subprocess.run(["unshare", "-rm", "sh", "-c", script, "sh", str(disk), *report], capture_output=True,
                          text=True, timeout=300)
    assert done.stdout.splitlines() == ["exit 2"], done  # nothing left on the full disk, not even a temporary
    err = done.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("radiance report: error: the disk is full"), err


@pytest.mark.skipif(not Path("/sys").is_dir(), reason="no /sys on this system")
@pytest.mark.slow  # the module's fit and render
def test_out_where_no_file_can_be_made_is_one_line(rendered, capsys):
    # os.access says yes to root under /sys, where creating a file still fails: the probe file finds out.
    out = Path("/sys/radiance-report-test/report.html")
    assert main(["report", str(rendered), "--out", str(out)]) == 2
    assert "cannot write" in _error_line(capsys)
    assert not out.parent.exists()


@pytest.mark.browser
@pytest.mark.slow
@needs_browser
def test_reports_load_in_headless_chromium(report, comparison, tmp_path_factory):
    shots = tmp_path_factory.mktemp("screenshots")
    with chromium() as driver:
        for name, html in (("run", report), ("compare", comparison / "report.html")):
            page = load(driver, html)
            images, problems = page.images, page.problems
            screenshot(driver, shots / f"{name}_first_screen.png")
            screenshot(driver, shots / f"{name}_full_page.png", full_page=True)
            print(f"\n{name} report screenshots: {shots / f'{name}_first_screen.png'} and "
                  f"{shots / f'{name}_full_page.png'}")
            assert len(images) == len(_Page(html.read_text()).images) >= 5
            broken = [i["src"] for i in images if not i["complete"] or i["width"] == 0]
            assert not broken, broken
            assert not problems, problems
    from PIL import Image

    with Image.open(shots / "run_first_screen.png") as im:
        assert im.size == (1280, 900) and len(np.unique(np.asarray(im.convert("L")))) > 50  # drawn, not blank


def test_milestones_times_and_model_rows():
    from radiance.report.epochs import epoch_seconds, milestone_epochs
    from radiance.report.sources import model_rows

    assert milestone_epochs([1, 2, 3]) == [1, 2, 3]
    assert milestone_epochs(list(range(1, 21))) == [5, 10, 15, 20]
    assert milestone_epochs(list(range(1, 13))) == [5, 10, 12]  # the last epoch always
    assert epoch_seconds([{"elapsed_s": 2.0}, {"elapsed_s": 5.0}]) == [2.0, 3.0]  # elapsed_s is cumulative
    rows = [{"model": "grid", "psnr": 30.0}]
    assert model_rows(rows) == model_rows({"models": rows}) == model_rows({"grid": {"psnr": 30.0}}) == rows
    assert model_rows({"note": "x"}) == []


def test_comparison_tables_come_from_summary_md():
    from radiance.report.markdown import markdown_blocks
    from radiance.report.page import Para, Table

    text = "# Comparison\n\nat equal epochs\n\n| model | PSNR 10 |\n|---|---:|\n| grid | 30.10 |\n| nerf | 25.00 |\n"
    assert markdown_blocks(text) == [Para("Comparison"), Para("at equal epochs"),
                                     Table(("model", "PSNR 10"), (("grid", "30.10"), ("nerf", "25.00")))]
