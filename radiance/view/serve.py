"""``radiance view RUN``: a fitted run in the viewer, its checkpoint chosen with a slider, until stopped.

Everything Dr.Jit does here runs on the calling thread: loading checkpoints and drawing frames; viser's
thread only reports the browsers' cameras and the slider (radiance.view.viewer).
"""

from __future__ import annotations

import threading
from typing import Callable

from radiance.errors import InputError
from radiance.export.fitted import Fitted, load_fitted
from radiance.render.image import render_image
from radiance.render.interpolate import quaternion
from radiance.train.checkpoint_files import latest_epoch
from radiance.view.capture import draw_capture, first_view
from radiance.view.frames import ViewPoint, frame_camera
from radiance.view.viewer import CHUNK_RAYS, Viewer

IDLE_S = 0.5  # longest sleep between checks for a stop


def first_photo_view(fitted: Fitted, size: int) -> ViewPoint:
    """The first photo's viewpoint on a ``size`` x ``size`` canvas."""
    cam = fitted.scene.cameras[0]
    return ViewPoint(tuple(cam.center), tuple(quaternion(cam.world_from_cam[:3, :3])), cam.fov[1], size, size)


def warm_up(fitted: Fitted, long_side: int) -> None:
    """Draw one frame of ``long_side`` x ``long_side`` pixels from the first photo's viewpoint before any
    browser connects, so the first browser's frame finds its kernels compiled (or loaded from Dr.Jit's
    kernel cache) and the decoder's buffers grown to the largest frame of that long side."""
    cam = frame_camera(first_photo_view(fitted, long_side), long_side)
    render_image(fitted.field, cam, fitted.background, CHUNK_RAYS)


def note(fitted: Fitted) -> str:
    """The panel's line for a run at a checkpoint."""
    return f"**{fitted.run_dir.name}**, epoch {fitted.epoch} of {latest_epoch(fitted.run_dir)}"


def serve_run(viewer: Viewer, fitted: Fitted, stop: Callable[[], bool], ready: threading.Event | None = None) -> None:
    """Show ``fitted``'s run in ``viewer``, with a slider over its checkpoint epochs, until ``stop()`` says so
    (asked at least every IDLE_S seconds, between frames); ``ready`` is set once the capture is drawn and
    the kernels warm."""
    draw_capture(viewer.server.scene, fitted)
    first_view(viewer.server.initial_camera, fitted)
    warm_up(fitted, viewer.res)
    wanted = [fitted.epoch]  # the slider's epoch, written on viser's thread
    slider = viewer.server.gui.add_slider("checkpoint epoch", min=1, max=max(latest_epoch(fitted.run_dir), 1),
                                          step=1, initial_value=fitted.epoch)

    @slider.on_update
    def _(_event) -> None:
        wanted[0] = int(slider.value)
        viewer.wake()

    viewer.changed(note(fitted))
    if ready is not None:
        ready.set()
    while not stop():
        if wanted[0] != fitted.epoch:
            try:
                fitted = load_fitted(fitted.run_dir, wanted[0])
                viewer.changed(note(fitted))
            except InputError as exc:  # a checkpoint deleted meanwhile: say so, keep showing the last one
                viewer.status.content = f"epoch {wanted[0]}: {exc}"
                wanted[0] = fitted.epoch
        viewer.draw_due(lambda: (fitted.field, fitted.background))
        viewer.wait(IDLE_S)
