"""The ``room`` scene (the table's objects inside walls, beyond the box) and the forward rig, tiny renders."""

from __future__ import annotations

import json

import numpy as np
import OpenEXR
import pytest

from radiance import camera
from radiance.cli import main
from radiance.data import load_dataset
from scenes import SCENES, room

pytestmark = pytest.mark.slow  # synthesizes the room with Mitsuba

ARGS = ["--views", "4", "--test-views", "1", "--res", "32", "--spp", "4", "--seed", "5"]


def read_depth(path) -> np.ndarray:
    with OpenEXR.File(str(path)) as f:
        return np.asarray(f.channels()["Y"].pixels)


@pytest.fixture(scope="module")
def rooms(tmp_path_factory):
    """name -> folder of the room rendered with the hemisphere (360) and the forward rig."""
    out = {}
    for rig in ("hemisphere", "forward"):
        out[rig] = tmp_path_factory.mktemp("room") / rig
        assert main(["synth", "room", str(out[rig]), *ARGS, "--rig", rig]) == 0
    return out


def box_exit(origins: np.ndarray, dirs: np.ndarray, lo, hi) -> np.ndarray:
    """(N,) distance along each ray (from inside or in front of the box) to where it leaves [lo, hi]."""
    with np.errstate(divide="ignore"):
        t = np.stack([(lo - origins) / dirs, (hi - origins) / dirs])
    return np.nanmin(np.max(t, axis=0), axis=1)


def test_manifest_records_the_object_box_no_backdrop_and_the_rig(rooms):
    for rig, folder in rooms.items():
        man = json.loads((folder / "manifest.json").read_text())
        assert man["scene"] == "room" and man["rig"] == rig and man["background"] is None
        assert man["bbox"] == [list(SCENES["table"].bbox[0]), list(SCENES["table"].bbox[1])]
        ds = load_dataset(folder)
        assert ds.background is None  # a real background: a fit must not assume a colour behind the box
        np.testing.assert_array_equal(ds.bbox, SCENES["room"].bbox)
        assert ds.images.shape == (5, 32, 32, 3) and ds.images.std() > 0.05


def test_background_pixels_lie_beyond_the_box_on_the_walls_and_floor(rooms):
    lo, hi = (np.asarray(b, np.float64) for b in SCENES["room"].bbox)
    folder = rooms["hemisphere"]
    cams, _ = camera.from_llff_rows(np.load(folder / "poses_bounds.npy", allow_pickle=False))
    names = sorted(p.stem for p in (folder / "depth").glob("*.exr"))
    outside_total = 0
    for cam, name in zip(cams, names):
        depth = read_depth(folder / "depth" / f"{name}.exr")
        assert np.all(depth > 0)  # every ray hits something: the room or an object
        v, u = np.mgrid[0:32, 0:32] + 0.5
        o, d = camera.pixel_rays(cam, u.ravel(), v.ravel())
        t = depth.ravel() / (d @ cam.world_from_cam[:3, 2])  # z-depth -> distance along the ray
        p = o + d * t[:, None]
        outside = np.any(p < lo - 1e-3, axis=1) | np.any(p > hi + 1e-3, axis=1)
        # what lies outside the box is the room: on the floor, a wall or the sky over the opening
        on_room = (np.abs(p[:, 2:] - [room.FLOOR_Z, room.WALL_TOP]) < 1e-3).any(1)
        on_room |= (np.abs(np.abs(p[:, :2]) - room.HALF_WIDTH) < 1e-3).any(1)
        assert np.all(on_room[outside])
        # a background pixel's surface lies beyond where its ray leaves the box
        assert np.all(t[outside] >= box_exit(o[outside], d[outside], lo, hi) - 1e-3)
        outside_total += outside.sum()
    assert outside_total > 0.3 * 32 * 32 * len(names)  # the room fills much of every view


def test_forward_rig_is_forward_facing_and_the_hemisphere_is_not(rooms):
    fwd, hemi = load_dataset(rooms["forward"]), load_dataset(rooms["hemisphere"])
    assert fwd.frame.forward_facing and not hemi.frame.forward_facing
    axes = np.stack([c.world_from_cam[:3, 2] for c in fwd.cameras])
    assert np.allclose(axes, axes[0])  # the forward rig: one orientation, centres on a small patch
