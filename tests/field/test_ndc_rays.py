"""NDC rays in Dr.Jit agree with frame.NdcSpace's numpy maps, and a grid field in NDC renders world depth."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from radiance import camera, frame
from radiance.camera import Camera
from radiance.config import FieldConfig
from radiance.field.grid import VoxelField
from radiance.field.volume import ndc_rays, world_t
from radiance.render.image import to_rays


def rig():
    """Forward-facing: 12 cameras on a small patch looking along +y, near 2, far 10."""
    rng = np.random.default_rng(0)
    cams = [Camera(camera.look_at([rng.uniform(-.3, .3), 0, rng.uniform(-.2, .2)],
                                  [rng.uniform(-.2, .2), 5, rng.uniform(-.2, .2)], [0, 0, 1]),
                   60.0, 60.0, 40.0, 30.0, 80, 60) for _ in range(12)]
    return cams, np.column_stack([np.full(12, 2.0), np.full(12, 10.0)])


def test_ndc_rays_are_the_world_rays_in_ndc():
    cams, bounds = rig()
    space = frame.ndc_space(cams, bounds)
    rng = np.random.default_rng(1)
    o, d = camera.pixel_rays(cams[3], rng.uniform(0, 80, 64), rng.uniform(0, 60, 64))
    o, d = np.repeat(o, 5, axis=0), np.repeat(d, 5, axis=0)  # each ray five times, a point at another depth each
    nd = ndc_rays(space, *to_rays(o, d))
    org, dirs = np.asarray(nd.origins).T, np.asarray(nd.dirs).T
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(org[:, 2], -1.0, atol=1e-6)  # every ray starts on the near plane
    frac = np.tile([0.0, 0.2, 0.5, 0.8, 0.95], 64)
    s = frac * np.asarray(nd.span)
    t = np.asarray(world_t(nd, mi.Float(s.astype(np.float32)), space.near))
    world = o + t[:, None] * d
    ndc_points = org + s[:, None] * dirs
    # the NDC point at distance s and the world point at world_t(s) are one point
    np.testing.assert_allclose(space.to_ndc(world), ndc_points, atol=2e-3)
    np.testing.assert_allclose(ndc_points[frac == 0.95][:, 2], 0.9, atol=1e-4)  # z' = -1 + 2 s / span


def test_ndc_field_renders_world_depth_of_a_wall():
    cams, bounds = rig()
    space = frame.ndc_space(cams, bounds)
    box = frame.ndc_box(space, cams)
    cfg = FieldConfig(grid_res=64, grid_res_start=64, features=4, hidden=8, layers=1, view_freqs=0, outer_res=0)
    field = VoxelField(cfg, box[0], box[1], ndc=space)
    params = field.initial_params()
    z_wall = 5.0  # a dense slab at reference depth 5: NDC z' = 1 - 2 near / 5
    zc = (np.arange(field.shape[0]) + 0.5) / field.shape[0] * 2.0 - 1.0
    density = np.full(field.shape + (1,), -20.0, np.float32)
    density[np.abs(zc - (1 - 2 * space.near / z_wall)) < 0.03] = 40.0
    params = {**params, "density": mi.TensorXf(density), "features": mi.TensorXf(np.zeros(field.shape + (4,), np.float32))}
    field.load(params)
    cam = cams[0]
    o, d = camera.pixel_rays(cam, np.array([40.0, 10.0, 70.0]), np.array([30.0, 10.0, 50.0]))
    with dr.suspend_grad():
        out = field.render(*to_rays(o, d), mi.Float([0.5, 0.5, 0.5]), mi.Array3f(1, 1, 1))
    np.testing.assert_allclose(np.asarray(out.opacity), 1.0, atol=1e-3)
    hit = o + np.asarray(out.depth)[:, None] * d  # depth is world distance along the ray
    ref_depth = (hit - (-space.ref_from_world[:3, :3].T @ space.ref_from_world[:3, 3])) @ space.ref_from_world[2, :3]
    np.testing.assert_allclose(ref_depth, z_wall, rtol=0.03)
    assert np.linalg.norm(field.center - (-space.ref_from_world[:3, :3].T @ space.ref_from_world[:3, 3])) > 1.0


def test_auto_grid_puts_one_voxel_on_one_pixel_footprint():
    from types import SimpleNamespace

    from radiance.train.grid_model import auto_grid_res

    box = np.array([[-1.0, -1.0, -0.5], [1.0, 1.0, 0.5]])
    cams = [Camera(camera.look_at(4.0 * np.array([np.cos(a), np.sin(a), 0.0]), [0, 0, 0]), 100.0, 100.0, 40.0,
                   30.0, 80, 60) for a in np.linspace(0, 6, 8)]
    photos = SimpleNamespace(cameras=cams)
    assert auto_grid_res(photos, box[0], box[1], None) == 50  # side 2 / (4 units / 100 px)
    far = SimpleNamespace(cameras=[Camera(c.world_from_cam, 1000.0, 1000.0, 40.0, 30.0, 80, 60) for c in cams])
    assert auto_grid_res(far, box[0], box[1], None) == 224  # capped
    fw, bounds = rig()
    space = frame.ndc_space(fw, bounds)
    nbox = frame.ndc_box(space, fw)
    # NDC: a pixel spans 2 / W = 1 / 40 in x'; the box's longest side in those units
    assert auto_grid_res(SimpleNamespace(cameras=fw), nbox[0], nbox[1], space) == round((nbox[1] - nbox[0]).max() * 40)
