"""The live viewer (radiance.view): browser cameras as Cameras, when frames fall due, `radiance view` on bad
input and until Ctrl-C, and viser's page in headless Chromium showing a fitted run and a fit in progress."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from browser import chromium, load, logged_errors, needs_browser, screenshot
from radiance.camera import look_at, project
from radiance.cli import build_parser, fit_config, main
from radiance.render.interpolate import quaternion
from radiance.view.frames import SETTLE_S, Schedule, Shown, ViewPoint, frame_camera


FADE_IN_S = 6.0  # viser's page fades its scene in after loading (slowly, in software WebGL)


def view_of(world_from_cam, fov_y=math.radians(60), width=800, height=600) -> ViewPoint:
    return ViewPoint(tuple(world_from_cam[:3, 3]), tuple(quaternion(world_from_cam[:3, :3])), fov_y, width, height)


# ---------------------------------------------------------------- cameras and schedules (no rendering)

def test_frame_camera_sees_what_viser_shows():
    pose = look_at((3.0, -2.0, 1.0), (0.0, 0.0, 0.0), up=(0, 0, 1))
    cam = frame_camera(view_of(pose), 128)
    assert (cam.width, cam.height) == (128, 96)  # the canvas's 4:3, 128 px on the long side
    np.testing.assert_allclose(cam.world_from_cam, pose, atol=1e-12)
    # The look-at point lands at the centre; a point half the vertical fov above the axis, on the top edge.
    up_in_world = -pose[:3, 1]
    top = pose[:3, 3] + pose[:3, 2] + math.tan(math.radians(30)) * up_in_world
    u, v, _ = project(cam, np.array([[0.0, 0.0, 0.0], top]))
    np.testing.assert_allclose(np.stack([u, v], axis=1), [[64, 48], [64, 0]], atol=1e-9)
    assert frame_camera(view_of(pose, width=100, height=50), 512).width == 100  # never above the canvas


def test_schedule_previews_while_moving_then_draws_full_once_rested():
    a = view_of(look_at((3, 0, 0), (0, 0, 0)))
    b = view_of(look_at((0, 3, 0), (0, 0, 0)))
    s = Schedule()
    assert s.due(0.0, 1, 512, 128) is None  # no camera yet
    s.move(a, 0.0)
    assert s.due(0.0, 1, 512, 128) == 512  # the first frame is full size at once
    s.shown = Shown(a, 1, 512)
    assert s.due(5.0, 1, 512, 128) is None and s.wake_at(1, 512) is None
    s.move(b, 10.0)
    assert s.due(10.0, 1, 512, 128) == 128  # moving: small frames
    s.shown = Shown(b, 1, 128)
    assert s.due(10.1, 1, 512, 128) is None  # its preview is current: wait for the camera to rest
    assert s.wake_at(1, 512) == pytest.approx(10.0 + SETTLE_S)
    assert s.due(10.0 + SETTLE_S, 1, 512, 128) == 512
    s.shown = Shown(b, 1, 512)
    assert s.due(20.0, 2, 512, 128) == 512  # a new field version, camera at rest: full size
    s.move(b, 30.0)  # the same viewpoint again is no move
    assert s.due(30.0, 1, 512, 128) is None


def test_view_refuses_a_folder_that_is_no_run(tmp_path, capsys):
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("radiance view: error: ") and "not a run folder" in err[0], err
    assert main(["view", str(tmp_path / "missing"), "--port", "70000"]) == 2  # a bad flag is one line too
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


# ---------------------------------------------------------------- a real run, a real browser

def wait_for(condition, seconds: float, what: str):
    """Poll ``condition()`` until truthy (returns it) or fail after ``seconds``."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"no {what} within {seconds} s")


def stopped_by_ctrl_c(args: list[str]) -> tuple[int, str, str]:
    """Start ``radiance ARGS``, read its stdout up to the line that says Ctrl-C stops it, send SIGINT;
    (exit status, stdout, stderr)."""
    cmd = [sys.executable, "-c", "import sys; from radiance.cli import main; sys.exit(main(sys.argv[1:]))", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        while not (lines and lines[-1].rstrip().endswith("Ctrl-C stops it")):
            line = proc.stdout.readline()
            assert line, (lines, proc.stderr.read())
            lines.append(line)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, "".join(lines) + out, err


@pytest.mark.slow
def test_view_serves_until_ctrl_c(run):
    status, out, err = stopped_by_ctrl_c(["view", str(run), "--port", "0"])
    assert status == 0 and out.splitlines()[-1] == "viewer stopped", (out, err)
    assert "Traceback" not in err, err


@pytest.mark.slow
def test_fit_view_trains_then_shows_the_run_until_ctrl_c(data, tmp_path):
    out = tmp_path / "watched"
    status, stdout, err = stopped_by_ctrl_c(["fit", str(data), "--out", str(out), "--preset", "tiny", "--epochs", "1",
                                             "--no-progress", "--view", "--port", "0"])
    lines = stdout.splitlines()
    assert status == 0 and lines[0].startswith("viewer at http://localhost:"), (stdout, err)
    assert any(line.startswith("fitted 1 epochs") for line in lines) and lines[-1] == "viewer stopped", stdout
    assert (out / "ckpt" / "epoch_001.npz").is_file() and "Traceback" not in err, err


@pytest.mark.browser
@pytest.mark.slow
@needs_browser
def test_viewer_page_draws_the_run_follows_the_camera_and_its_epoch_slider(run, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    from radiance.export.fitted import load_fitted
    from radiance.view.serve import serve_run
    from radiance.view.viewer import Viewer

    stop, ready = threading.Event(), threading.Event()
    with Viewer(port=0, res=192) as viewer:
        server = threading.Thread(target=serve_run, args=(viewer, load_fitted(run), stop.is_set, ready))
        server.start()
        try:
            assert ready.wait(120)
            with chromium() as driver:
                page, opened = load(driver, viewer.url), time.monotonic()
                first = wait_for(lambda: viewer.sent, 60, "first frame")[0]
                assert (first.width, first.height) == (192, 135)  # full size at once, the canvas's 1280:900
                client = viewer.server.get_clients()[first.client_id]
                time.sleep(1.0)  # let the page settle: later messages must still be errors-free
                before = len(viewer.sent)
                client.camera.position = client.camera.position + 0.3 * (client.camera.look_at - client.camera.position)
                moved = wait_for(lambda: viewer.sent[before:], 30, "frame after the camera moved")
                wait_for(lambda: viewer.sent[-1].width == 192 and len(viewer.sent) > before, 30, "full frame")
                epoch_box = [i for i in driver.find_elements(By.CSS_SELECTOR, "input[type=text]")
                             if i.get_attribute("value") == "6"]  # the checkpoint slider's number box
                assert len(epoch_box) == 1
                epoch_box[0].send_keys(Keys.CONTROL, "a")
                epoch_box[0].send_keys("3", Keys.ENTER)
                wait_for(lambda: viewer.sent[-1].version == 2, 30, "frame of epoch 3")
                assert viewer.status.content == "**run**, epoch 3 of 6"
                time.sleep(max(0.0, opened + FADE_IN_S - time.monotonic()))
                screenshot(driver, tmp_path / "viewer.png")
                print(f"\nviewer screenshot: {tmp_path / 'viewer.png'}")
                problems = page.problems + logged_errors(driver)
        finally:
            stop.set()
            server.join(60)
    assert moved[0].client_id == first.client_id
    assert not problems, problems
    from PIL import Image

    with Image.open(tmp_path / "viewer.png") as im:  # drawn: the field's frame and viser's panel, not blank
        assert len(np.unique(np.asarray(im.convert("L")))) > 50


@pytest.mark.browser
@pytest.mark.slow
@needs_browser
def test_fit_view_redraws_the_field_while_it_trains(data, tmp_path):
    from radiance.stages import run_fit
    from radiance.view.live import LiveView
    from radiance.view.viewer import Viewer

    class Enough(Exception):
        """The step hook's way out of the fit once the browser was sent three versions (or time ran out)."""

    out = tmp_path / "live"
    cfg = fit_config(build_parser().parse_args(["fit", str(data), "--out", str(out), "--preset", "tiny",
                                                "--epochs", "100"]))
    with Viewer(port=0, res=96) as viewer, chromium() as driver:
        driver.get(viewer.url)
        wait_for(lambda: viewer.connected_at, 60, "browser connection")
        live, deadline = LiveView(viewer, refresh_s=0.2), time.monotonic() + 120

        def on_step(run):  # a redraw waits 4x the last draw's time: on a slow machine two epochs are too few
            live(run)
            if len({f.version for f in viewer.sent}) >= 3 or time.monotonic() > deadline:
                raise Enough

        with pytest.raises(Enough):  # the fit was still training when the last redraw came
            run_fit(cfg, out, resume=False, progress=False, announce=lambda line: None, on_step=on_step)
        problems = logged_errors(driver)
    versions = sorted({f.version for f in viewer.sent})
    assert len(versions) >= 3, versions  # the first frame, then redraws as the parameters changed
    assert all(f.width == 96 for f in viewer.sent)
    assert not problems, problems
