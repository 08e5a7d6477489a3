"""camera.py against Mitsuba itself: sensor rays, and renders through converted poses."""

from __future__ import annotations

import mitsuba as mi
import numpy as np

from radiance import camera
from radiance.camera import Camera


def sensor_dict(cam: Camera, spp: int = 4) -> dict:
    """Mitsuba perspective sensor dict for ``cam`` (fov along x, principal point offsets)."""
    s = camera.mitsuba_perspective(cam)
    return {"type": "perspective", "fov": s["fov_x_deg"], "fov_axis": "x",
            "principal_point_offset_x": s["principal_point_offset_x"],
            "principal_point_offset_y": s["principal_point_offset_y"],
            "to_world": mi.ScalarTransform4f(camera.mitsuba_to_world(cam)),
            "film": {"type": "hdrfilm", "width": cam.width, "height": cam.height, "rfilter": {"type": "box"}},
            "sampler": {"type": "independent", "sample_count": spp}}


def off_centre_camera() -> Camera:
    pose = camera.look_at([1.5, -3.0, 2.0], [0.2, 0.1, -0.1])
    return Camera(pose, 40.0, 40.0, 24 + 5.3, 18 - 3.7, 48, 36)  # non-square image, shifted principal point


def test_pixel_rays_match_mitsuba_sample_ray():
    cam = off_centre_camera()
    sensor = mi.load_dict(sensor_dict(cam))
    v, u = np.mgrid[0:cam.height:5, 0:cam.width:5].astype(np.float64) + np.array([0.5, 0.25])[:, None, None]
    u, v = u.ravel() + 0.1, v.ravel()
    ray, _ = sensor.sample_ray(0.0, 0.0, mi.Point2f(u / cam.width, v / cam.height), mi.Point2f(0.5, 0.5))
    d_mi = np.stack([ray.d.x.numpy(), ray.d.y.numpy(), ray.d.z.numpy()], axis=1)
    o_mi = np.stack([ray.o.x.numpy(), ray.o.y.numpy(), ray.o.z.numpy()], axis=1)
    origins, dirs = camera.pixel_rays(cam, u, v)
    np.testing.assert_allclose(d_mi, dirs, atol=1e-5)
    # Mitsuba starts rays on the near plane, on the same line through the camera centre.
    np.testing.assert_allclose(np.cross(o_mi - origins, dirs), 0.0, atol=1e-5)


def render(cam: Camera) -> np.ndarray:
    """(H, W, 3) linear render of a small asymmetric test scene (sphere, cube, env) through ``cam``."""
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "direct"}, "sensor": sensor_dict(cam),
        "env": {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}},
        "light": {"type": "point", "position": [2.0, -1.0, 3.0], "intensity": {"type": "rgb", "value": [20, 10, 5]}},
        "ball": {"type": "sphere", "center": [0.3, 0.0, 0.0], "radius": 0.5,
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.8, 0.2, 0.1]}}},
        "box": {"type": "cube", "to_world": mi.ScalarTransform4f().translate([-0.6, 0.4, -0.2]).scale(0.3),
                "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.1, 0.3, 0.8]}}},
    })
    return mi.render(scene, seed=3).numpy()


def test_render_through_llff_rows_matches_original():
    pose = camera.look_at([2.0, -2.5, 1.5], [0.0, 0.0, 0.0])
    cam = Camera(pose, 45.0, 45.0, 20.0, 16.0, 40, 32)
    cams, _ = camera.from_llff_rows(np.stack([camera.to_llff_row(cam, 1.0, 6.0)]))
    a, b = render(cam), render(cams[0])
    assert a.std() > 0.05  # the view sees the objects, not only the background
    # The same rays up to float rounding: identical except for rare silhouette pixels.
    assert np.mean(np.abs(a - b) > 1e-4) < 0.01 and np.abs(a - b).mean() < 1e-4


def test_principal_point_offset_moves_image_like_project():
    # The centre of a sphere projects where camera.project says, off-centre principal point included.
    cam = off_centre_camera()
    img = render(cam)
    u, v, _ = camera.project(cam, np.array([[0.3, 0.0, 0.0]]))
    redness = img[..., 0] - img[..., 2]
    ys, xs = np.nonzero(redness > 0.5 * redness.max())
    assert abs(xs.mean() + 0.5 - u[0]) < 2.0 and abs(ys.mean() + 0.5 - v[0]) < 2.0
