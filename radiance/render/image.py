"""Whole views of a field: a Camera's pixel rays (numpy, and as Dr.Jit arrays) and its image rendered in
chunks of rays.

Renders are sRGB-encoded colours in [0, 1] (what the fields composite), depth is camera z-depth in world
units. ``field`` is any field with ``render(origins, dirs, jitter, background) -> RayOutput``
(field.volume).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from radiance.camera import pixel_rays


def to_rays(origins: np.ndarray, dirs: np.ndarray) -> tuple[mi.Array3f, mi.Array3f]:
    """Dr.Jit Array3f rays from numpy (n, 3) origins and unit directions."""
    return (mi.Array3f(np.ascontiguousarray(origins.T, dtype=np.float32)),
            mi.Array3f(np.ascontiguousarray(dirs.T, dtype=np.float32)))


def camera_rays(cam) -> tuple[np.ndarray, np.ndarray]:
    """Rays through every pixel centre of a Camera: origins and directions (H * W, 3) float32, row-major."""
    v, u = np.mgrid[0:cam.height, 0:cam.width] + 0.5
    o, d = pixel_rays(cam, u.reshape(-1), v.reshape(-1))
    return o.astype(np.float32), d.astype(np.float32)


def render_image(field, cam, background: mi.Array3f, chunk: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render a whole Camera view in chunks of ``chunk`` rays, without gradients.

    Returns rgb (H, W, 3) float32 sRGB-encoded, depth (H, W) float32 camera z-depth (world units, 0 where
    opacity < 0.5) and opacity (H, W) float32.
    """
    o, d = camera_rays(cam)
    rgb, dist, alpha = [], [], []
    with dr.suspend_grad():
        for s in range(0, len(o), chunk):
            ro, rd = to_rays(o[s:s + chunk], d[s:s + chunk])
            out = field.render(ro, rd, dr.full(mi.Float, 0.5, dr.width(ro)), background)
            rgb.append(np.asarray(out.rgb).T)
            dist.append(np.asarray(out.depth))
            alpha.append(np.asarray(out.opacity))
    rgb, dist, alpha = np.concatenate(rgb), np.concatenate(dist), np.concatenate(alpha)
    z_per_t = d @ cam.world_from_cam[:3, 2]  # unit ray direction's component along the optical axis
    depth = np.where(alpha >= 0.5, dist / np.maximum(alpha, 1e-6) * z_per_t, 0.0)
    shape = (cam.height, cam.width)
    return (np.clip(rgb, 0, 1).reshape(*shape, 3).astype(np.float32), depth.reshape(shape).astype(np.float32),
            alpha.reshape(shape).astype(np.float32))
