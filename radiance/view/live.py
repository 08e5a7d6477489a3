"""``radiance fit --view``: the field being fitted, in the viewer, drawn between training steps.

The fit calls a LiveView after every step (radiance.train.fit's ``on_step``) on its own thread, which owns
the field's Dr.Jit arrays. A browser that moves gets its frames at once; every browser is redrawn with the
latest parameters at most every REFRESH_S seconds (by default), and never more often than keeps the drawing
under a fifth of the time (a redraw that took d seconds waits at least 4 d), so watching slows the fit little.
"""

from __future__ import annotations

import time

from radiance.export.fitted import Fitted
from radiance.train.optim import background_color
from radiance.view.capture import draw_capture, first_view
from radiance.view.viewer import Viewer

REFRESH_S = 2.0


class LiveView:
    """The step hook of a fit shown in ``viewer``, redrawn every ``refresh_s`` seconds at most; call it with
    the fit in progress (radiance.train.fit.FitRun)."""

    def __init__(self, viewer: Viewer, refresh_s: float = REFRESH_S):
        self.viewer, self.refresh_s = viewer, refresh_s
        self.started = False
        self.refresh_at = 0.0

    def __call__(self, run) -> None:
        viewer = self.viewer
        if not self.started:
            field, background = current_field(run)
            fitted = Fitted(run.run_dir, run.epoch, run.model.cfg, run.scene, field, background)
            draw_capture(viewer.server.scene, fitted)
            first_view(viewer.server.initial_camera, fitted)
            self.started = True
        start = time.perf_counter()
        if start >= self.refresh_at:
            viewer.changed(f"training **{run.run_dir.name}**: epoch {run.epoch + 1}, step {run.step}")
            self.refresh_at = start + self.refresh_s
        if viewer.draw_due(lambda: current_field(run)):
            end = time.perf_counter()
            self.refresh_at = max(self.refresh_at, end + 4 * (end - start))


def current_field(run):
    """(field, background Array3f) of the fit ``run`` with the parameters of its last step."""
    run.model.field.load(run.opt)  # the step's update replaced some arrays after its render loaded them
    return run.model.field, background_color(run.opt, run.background)
