"""Time from a client connecting to `radiance view` to its first 256 x 256 frame being sent; then a camera
move's preview and full frames.

Serves a fitted run (given, or a tiny-preset fit of an 8-view 32 x 32 `table` synth it makes under --work)
as `radiance view RUN --res 256` does, on a square canvas, and prints where the time goes: loading the
checkpoint, the warm-up frame drawn before any client connects (kernel compiles, or loads from Dr.Jit's
kernel cache in ~/.drjit), then connect -> frame sent, split into render and encode + send. Two clients:

- a bare websocket client speaking viser's protocol (it sends the camera message a browser sends, and
  reads what comes back): the server's own time, as for a browser on another machine; the target is this
  first frame within 1 s on 2 cores;
- headless Chromium (tests/browser.py) on the same cores: its software WebGL competes with the render
  (its first frame only).

    .venv/bin/python benchmarks/viewer_first_frame.py [RUN] [--res 256] [--work out/bench/viewer]
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

from radiance import backend
from radiance.cli import main as radiance

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the browser the tests drive
from browser import chromium  # noqa: E402


def parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", nargs="?", help="fitted run folder (default: a tiny fit made under --work)")
    p.add_argument("--res", type=int, default=256, help="long side of the full frame, and the square canvas "
                                                        "(default 256)")
    p.add_argument("--work", default="out/bench/viewer", help="where the tiny run is made when RUN is not given")
    return p.parse_args()


def tiny_run(work: Path) -> Path:
    """A 6-epoch tiny-preset fit of an 8 + 2 view 32 x 32 table synth (the tests' run), made once."""
    data, run = work / "table", work / "run"
    if not (run / "ckpt").is_dir():
        assert radiance(["synth", "table", str(data), "--views", "8", "--test-views", "2", "--res", "32",
                         "--spp", "16", "--seed", "3"]) == 0
        assert radiance(["fit", str(data), "--out", str(run), "--preset", "tiny", "--no-progress"]) == 0
    return run


def wait_for(condition, seconds: float = 120):
    end = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > end:
            raise SystemExit("timed out")
        time.sleep(0.002)


@contextmanager
def protocol_client(viewer, size: int):
    """A websocket client that opens on the viewer's first view with a ``size`` x ``size`` canvas, as a
    browser would; yields ``send(position)``, which reports the camera moved there. What the server sends
    back is read and dropped."""
    import msgspec
    import numpy as np
    import viser
    from websockets.sync.client import connect

    from radiance.camera import look_at
    from radiance.render.interpolate import quaternion

    first = viewer.server.initial_camera
    ws = connect(viewer.url.replace("http://", "ws://"), subprotocols=[f"viser-v{viser.__version__}"],
                 max_size=None, compression=None)
    threading.Thread(target=lambda: [None for _ in ws], daemon=True).start()

    def floats(v) -> list[float]:
        return [float(x) for x in np.asarray(v, float)]

    def send(position) -> None:
        pose = look_at(position, first.look_at, first.up)
        ws.send(msgspec.msgpack.encode({
            "type": "ViewerCameraMessage", "wxyz": floats(quaternion(pose[:3, :3])), "position": floats(position),
            "fov": float(first.fov), "near": 0.01, "far": 1000.0, "image_height": size, "image_width": size,
            "look_at": floats(first.look_at), "up_direction": floats(first.up)}))

    send(np.asarray(first.position, float))
    try:
        yield send
    finally:
        ws.close()


def report(viewer, name: str, move=None) -> None:
    """Print the first frame's timing after the client ``name`` connected; then, given ``move`` (a call that
    moves the camera), the frames that follow it."""
    wait_for(lambda: viewer.sent)
    first = viewer.sent[0]
    connected = viewer.connected_at[first.client_id]
    print(f"{name}: FIRST FRAME {first.width}x{first.height} sent {first.sent_at - connected:.3f} s after connecting "
          f"(render {first.render_s:.3f} s, encode + send {first.sent_at - connected - first.render_s:.3f} s)")
    if move is None:
        return
    n, t_move = len(viewer.sent), time.perf_counter()
    move()
    wait_for(lambda: len(viewer.sent) > n and viewer.sent[-1].width == first.width)
    for f in viewer.sent[n:]:
        print(f"{name}: after a camera move, {f.width}x{f.height} sent at +{f.sent_at - t_move:.3f} s "
              f"(render {f.render_s:.3f} s)")


def frame_breakdown(fitted, res: int) -> None:
    """Print where one steady-state res x res frame's render time goes: Dr.Jit's kernels (their execution
    time from the kernel history), the rest (the decoder's BLAS products in numpy, tracing, copies)."""
    import drjit as dr

    from radiance.render.image import render_image
    from radiance.view.serve import first_photo_view
    from radiance.view.frames import frame_camera
    from radiance.view.viewer import CHUNK_RAYS

    cam = frame_camera(first_photo_view(fitted, res), res)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()
    start = time.perf_counter()
    render_image(fitted.field, cam, fitted.background, CHUNK_RAYS)
    total = time.perf_counter() - start
    kernels = dr.kernel_history()
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    in_kernels = sum(k.get("execution_time", 0.0) for k in kernels) / 1e3
    print(f"a {res}x{res} frame again: {total:.3f} s = {len(kernels)} Dr.Jit kernels {in_kernels:.3f} s + decoder "
          f"BLAS, tracing and copies {total - in_kernels:.3f} s")


def main() -> None:
    args = parse()
    backend.use_variant("cpu")
    run = Path(args.run) if args.run else tiny_run(Path(args.work))
    from radiance.export.fitted import load_fitted
    from radiance.view.serve import serve_run, warm_up
    from radiance.view.viewer import Viewer

    t0 = time.perf_counter()
    fitted = load_fitted(run)
    t1 = time.perf_counter()
    warm_up(fitted, args.res)
    print(f"run {run} epoch {fitted.epoch}: checkpoint loaded in {t1 - t0:.2f} s; a first {args.res}x{args.res} "
          f"warm-up frame {time.perf_counter() - t1:.2f} s (compiles, or loads cached kernels; grows buffers)")
    frame_breakdown(fitted, args.res)

    for name in ("websocket client", "headless Chromium"):
        stop, ready = threading.Event(), threading.Event()
        with Viewer(port=0, res=args.res) as viewer:
            server = threading.Thread(target=serve_run, args=(viewer, fitted, stop.is_set, ready))
            server.start()
            ready.wait()
            if name == "websocket client":
                start = viewer.server.initial_camera
                closer = start.position + 0.2 * (start.look_at - start.position)  # a dolly a fifth of the way in
                with protocol_client(viewer, args.res) as send:
                    report(viewer, name, lambda: send(closer))
            else:
                with chromium(args.res, args.res) as driver:
                    driver.get(viewer.url)
                    report(viewer, name)
            stop.set()
            server.join()

if __name__ == "__main__":
    main()
