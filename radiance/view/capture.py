"""The capture drawn around the field in the viewer: every photo's camera as a frustum showing the photo,
the sparse points (COLMAP datasets), the box the field models, and the first view a browser opens on.

Cameras are radiance Cameras (OpenCV axes, camera-to-world), which is what viser's frustums take: ``wxyz``
is world_from_cam's rotation, ``position`` the camera centre, ``fov`` vertical (radians).
"""

from __future__ import annotations

import logging

import numpy as np

from radiance.errors import InputError
from radiance.export.fitted import Fitted, image_plan, object_box, scene_up
from radiance.images import thumbnail
from radiance.render.interpolate import quaternion

THUMB_PX = 96  # long side of the photo shown in each frustum
MAX_POINTS = 100_000  # sparse points sent to the browser (a random subset beyond)
BACK_OFF = 1.5  # the first view's distance from the box's centre, in the first photo's distances
TRAIN_COLOR, HELD_OUT_COLOR, BOX_COLOR, POINT_COLOR = (20, 20, 20), (230, 110, 0), (20, 110, 230), (90, 90, 90)


def draw_capture(scene_api, fitted: Fitted) -> None:
    """Add the capture of ``fitted`` (a run at a checkpoint, radiance.export.fitted) to viser's ``scene_api``:
    frustums (held-out views orange, with their photos while the dataset folder is there), sparse points and
    the box; and set the scene's up direction to the run's."""
    try:
        plan = image_plan(fitted)
    except InputError as exc:  # the dataset folder is gone: the cameras and the box still show
        logging.getLogger(__name__).warning("photos not shown: %s", exc)
        plan = None
    cams = fitted.scene.cameras
    lo, hi = object_box(fitted)
    size = float(np.linalg.norm(hi - lo))  # the box's diagonal sizes the frustums and the points
    photos = plan.paths if plan is not None and len(plan.paths) == len(cams) else (None,) * len(cams)
    held_out = set() if plan is None else set(plan.test.tolist())
    for i, (cam, photo) in enumerate(zip(cams, photos)):
        scene_api.add_camera_frustum(
            f"/cameras/{i:04d}", fov=cam.fov[1], aspect=cam.width / cam.height, scale=0.04 * size,
            thickness=2.0, thickness_units="screen", color=HELD_OUT_COLOR if i in held_out else TRAIN_COLOR,
            image=None if photo is None else thumbnail(photo, THUMB_PX), format="jpeg",
            wxyz=quaternion(cam.world_from_cam[:3, :3]), position=cam.center)
    if plan is not None and plan.points is not None and len(plan.points):
        points = plan.points
        if len(points) > MAX_POINTS:
            points = points[np.random.default_rng(0).choice(len(points), MAX_POINTS, replace=False)]
        scene_api.add_point_cloud("/points", points=points.astype(np.float32), colors=POINT_COLOR,
                                  point_size=0.004 * size)
    scene_api.add_box("/box", color=BOX_COLOR, dimensions=tuple(hi - lo), wireframe=True,
                      position=tuple(0.5 * (lo + hi)))
    scene_api.set_up_direction(tuple(scene_up(fitted)))


def first_view(initial_camera, fitted: Fitted) -> None:
    """Open browsers (viser's ``server.initial_camera``) on the box's centre, with the run's up, from between
    the first photo's camera and the one nearest it, BACK_OFF times as far: both frustums show, and neither
    stands in front of the object."""
    cams = fitted.scene.cameras
    lo, hi = object_box(fitted)
    center = 0.5 * (lo + hi)
    offsets = np.stack([c.center - center for c in cams])
    nearest = int(np.argsort(np.linalg.norm(offsets - offsets[0], axis=1))[1]) if len(cams) > 1 else 0
    direction = offsets[0] / np.linalg.norm(offsets[0]) + offsets[nearest] / np.linalg.norm(offsets[nearest])
    distance = BACK_OFF * 0.5 * (np.linalg.norm(offsets[0]) + np.linalg.norm(offsets[nearest]))
    initial_camera.position = tuple(center + distance * direction / np.linalg.norm(direction))
    initial_camera.look_at = tuple(center)
    initial_camera.up = tuple(scene_up(fitted))
    initial_camera.fov = cams[0].fov[1]
