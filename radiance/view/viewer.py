"""Viewer: a viser server that shows a radiance field, rendered by Dr.Jit, behind viser's own 3D scene.

viser serves its page and runs its event loop on a thread of its own; the browsers' camera messages only
update each browser's Schedule (radiance.view.frames) and wake the drawing thread. Frames are drawn by
whoever calls ``draw_due`` (the thread that owns the field's Dr.Jit arrays: ``radiance view``'s main loop,
or the fit between two training steps), and sent as each browser's background image, with depth, so the
frustums and the box hide behind the surface.
"""

from __future__ import annotations

import contextlib
import math
import sys
import threading
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import viser

from radiance.images import to_uint8
from radiance.render.image import render_image
from radiance.view.frames import Schedule, Shown, ViewPoint, frame_camera

PREVIEW_PX = 128  # long side of the frames drawn while the camera moves
FAR = 1e3  # world units: depth sent where the field is transparent (viser clips it to its far range)
CHUNK_RAYS = 1 << 16  # rays rendered at once: a 256 x 256 frame in one pass


@dataclass(frozen=True)
class SentFrame:
    """A frame sent to a browser: which, its size (pixels), its render seconds, when it was sent
    (time.perf_counter) and the field version it shows."""

    client_id: int
    width: int
    height: int
    render_s: float
    sent_at: float
    version: int


class Viewer:
    """A viser server on ``host``:``port`` (0: any free port) whose browsers see a field drawn at ``res``
    pixels on the long side once their camera rests; ``with Viewer(...)`` stops the server on exit.

    ``connected_at`` (client id -> time.perf_counter) and ``sent`` (every SentFrame) say what happened."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, res: int = 512, label: str = "radiance"):
        with contextlib.redirect_stdout(sys.stderr):  # viser's banner is a message, not a result line
            self.server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
        self.res, self.preview = res, min(res, PREVIEW_PX)
        self.version = 0
        self.connected_at: dict[int, float] = {}
        self.sent: list[SentFrame] = []
        self._schedules: dict[int, Schedule] = {}
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self.status = self.server.gui.add_markdown("waiting for the field")
        self.server.on_client_connect(self._connected)
        self.server.on_client_disconnect(self._disconnected)

    @property
    def url(self) -> str:
        host = self.server.get_host()
        return f"http://{'localhost' if host in ('0.0.0.0', '127.0.0.1') else host}:{self.server.get_port()}"

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc) -> None:
        with contextlib.redirect_stdout(sys.stderr):  # and so is its "Server stopped"
            self.server.stop()

    # ---------------------------------------------------------------- viser's thread: note, wake

    async def _connected(self, client) -> None:
        with self._lock:
            self.connected_at[client.client_id] = time.perf_counter()
            self._schedules[client.client_id] = Schedule()
        client.camera.on_update(self._moved)
        await self._moved(client.camera)

    async def _disconnected(self, client) -> None:
        with self._lock:
            self._schedules.pop(client.client_id, None)

    async def _moved(self, camera) -> None:
        if camera.image_width <= 0 or camera.image_height <= 0:  # a hidden canvas: nothing to draw
            return
        view = ViewPoint(tuple(map(float, camera.position)), tuple(map(float, camera.wxyz)), float(camera.fov),
                         int(camera.image_width), int(camera.image_height))
        with self._lock:
            schedule = self._schedules.get(camera.client.client_id)
            if schedule is not None:
                schedule.move(view, time.perf_counter())
        self.wake()

    # ---------------------------------------------------------------- the drawing thread

    def changed(self, note: str) -> None:
        """The field now shows something new (another checkpoint, further training): redraw every browser;
        ``note`` is shown in the panel."""
        self.version += 1
        self.status.content = note
        self.wake()

    def schedules(self) -> list[Schedule]:
        """A snapshot of each connected browser's Schedule (its latest camera and the frame last sent)."""
        with self._lock:
            return list(self._schedules.values())

    def wake(self) -> None:
        """End a ``wait`` now (from any thread): something wants drawing."""
        self._wake.set()

    def wait(self, timeout: float) -> None:
        """Sleep until a browser moves, the field changes, a resting camera's full frame falls due, or
        ``timeout`` seconds pass (at once when any of it happened since ``draw_due`` began)."""
        now = time.perf_counter()
        with self._lock:
            wakes = [s.wake_at(self.version, self.res) for s in self._schedules.values()]
        soonest = min((w for w in wakes if w is not None), default=math.inf)
        self._wake.wait(max(0.0, min(timeout, soonest - now)))

    def draw_due(self, source: Callable[[], tuple]) -> int:
        """Draw and send every frame due now; returns how many. ``source()`` gives (field, background
        Array3f) to render, and is called only when a frame is due."""
        self._wake.clear()  # what happens from here on ends the next wait
        drawn = 0
        for client_id, client in self.server.get_clients().items():
            with self._lock:
                schedule = self._schedules.get(client_id)
                side = None if schedule is None else schedule.due(time.perf_counter(), self.version, self.res,
                                                                  self.preview)
                view = None if side is None else schedule.view
            if side is None:
                continue
            if drawn == 0:
                field, background = source()
            self._send(client, frame_camera(view, side), field, background)
            with self._lock:
                schedule.shown = Shown(view, self.version, side)
            drawn += 1
        return drawn

    def _send(self, client, cam, field, background) -> None:
        """Render ``cam``'s view of ``field`` and send it as ``client``'s background image."""
        start = time.perf_counter()
        rgb, depth, _ = render_image(field, cam, background, CHUNK_RAYS)
        render_s = time.perf_counter() - start
        depth = np.where(depth > 0, depth, FAR)  # render_image gives 0 where the field is transparent
        client.scene.set_background_image(to_uint8(rgb), format="jpeg", jpeg_quality=90, depth=depth)
        client.flush()
        self.sent.append(SentFrame(client.client_id, cam.width, cam.height, render_s, time.perf_counter(),
                                   self.version))
