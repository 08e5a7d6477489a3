"""Loaders carry the scene frame: bbox from it, overrides (--center/--radius/--up), info, render paths."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from datasets import make_colmap, make_llff, make_synth

from radiance import camera, cli, frame
from radiance.camera import Camera
from radiance.data import load_dataset
from radiance.errors import InputError
from radiance.render.paths import orbit_cameras, orbit_path, path_cameras


def test_colmap_frame_uses_the_points_and_the_box_is_centre_plus_minus_radius(tmp_path):
    make_colmap(tmp_path)  # orbit of 9 cameras 4 units from the origin; 5 points within 0.87 of it
    ds = load_dataset(tmp_path)
    f = ds.frame
    assert not f.forward_facing and np.linalg.norm(f.center) < 1e-6
    dist = np.linalg.norm(np.random.default_rng(0).uniform(-0.5, 0.5, (5, 3)), axis=1)  # make_colmap's points
    r_view = frame.view_radius(ds.cameras, f.center)
    assert f.radius == pytest.approx(np.clip(np.percentile(dist, 95), 0.25 * r_view, r_view))
    np.testing.assert_allclose(ds.bbox, [f.center - f.radius, f.center + f.radius])


def test_overrides_set_the_frame_and_the_box(tmp_path):
    make_llff(tmp_path)
    ds = load_dataset(tmp_path, center=(1.0, 2.0, 3.0), radius=0.5, up=(0.0, 0.0, 2.0))
    np.testing.assert_allclose(ds.frame.center, [1, 2, 3])
    np.testing.assert_allclose(ds.frame.up, [0, 0, 1])
    np.testing.assert_allclose(ds.bbox, [[0.5, 1.5, 2.5], [1.5, 2.5, 3.5]])
    only_up = load_dataset(tmp_path, up=(0.0, 1.0, 0.0))
    assert np.allclose(only_up.frame.up, [0, 1, 0]) and np.allclose(only_up.bbox, load_dataset(tmp_path).bbox)
    with pytest.raises(InputError, match="--radius"):
        load_dataset(tmp_path, radius=-1.0)


def test_synth_keeps_its_exact_box_unless_overridden(tmp_path):
    make_synth(tmp_path)
    ds = load_dataset(tmp_path)
    np.testing.assert_array_equal(ds.bbox, [[-1, -1, -0.5], [1, 1, 0.5]])
    np.testing.assert_allclose(ds.frame.center, [0, 0, 0])
    assert ds.frame.radius == 1.0 and not ds.frame.forward_facing
    np.testing.assert_allclose(load_dataset(tmp_path, radius=2.0).bbox, [[-2, -2, -2], [2, 2, 2]])


def test_info_prints_the_frame(tmp_path, capsys):
    make_llff(tmp_path)
    assert cli.main(["info", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("frame"))
    assert "centre [" in line and "radius" in line and "up [" in line and "inward-facing" in line
    assert "(from the frame)" in next(x for x in out.splitlines() if x.startswith("bbox"))


def test_fit_flags_land_in_the_config(tmp_path):
    args = cli.build_parser().parse_args(["fit", str(tmp_path), "--out", str(tmp_path / "run"), "--center",
                                          "1,2,3", "--radius", "0.5", "--up", "0,0,1"])
    cfg = cli.fit_config(args)
    assert (cfg.frame.center, cfg.frame.radius, cfg.frame.up) == ((1.0, 2.0, 3.0), 0.5, (0.0, 0.0, 1.0))
    assert json.loads(cfg.to_json())["frame"] == {"center": [1.0, 2.0, 3.0], "radius": 0.5, "up": [0.0, 0.0, 1.0]}
    args = cli.build_parser().parse_args(["fit", str(tmp_path), "--out", str(tmp_path / "run"), "--center=-1,2,3"])
    assert cli.fit_config(args).frame.center == (-1.0, 2.0, 3.0)  # a leading minus needs the = form


@pytest.mark.parametrize("flag,value", [("--center", "1,2"), ("--center", "a,b,c"), ("--radius", "0"),
                                        ("--radius", "nan"), ("--up", "0,0,0")])
def test_bad_frame_flags_exit_2_with_one_line(flag, value, tmp_path, capsys):
    make_llff(tmp_path / "data")
    assert cli.main(["fit", str(tmp_path / "data"), "--out", str(tmp_path / "run"), flag, value]) == 2
    err = capsys.readouterr().err
    assert flag in err and err.count("\n") == 1
    assert not (tmp_path / "run").exists()


def forward_dataset(tmp_path):
    """An LLFF dataset whose 9 cameras sit on a small patch, all looking along +y."""
    make_llff(tmp_path, n=9)
    rng = np.random.default_rng(0)
    cams = [Camera(camera.look_at([rng.uniform(-0.3, 0.3), 0, rng.uniform(-0.2, 0.2)], [0, 5, 0]), 15.0, 15.0,
                   8.5, 6.5, 17, 13) for _ in range(9)]
    np.save(tmp_path / "poses_bounds.npy", np.stack([camera.to_llff_row(c, 2.0, 8.0) for c in cams]),
            allow_pickle=False)
    return load_dataset(tmp_path)


def test_forward_facing_llff_gets_the_frustum_box_and_the_spiral(tmp_path):
    ds = forward_dataset(tmp_path)
    assert ds.frame.forward_facing
    assert ds.bbox[0][1] > 1.5 and ds.bbox[1][1] < 8.5  # between near and far, ahead of the rig
    path = path_cameras(ds, "auto", ds.frame.center, 6)
    assert len(path) == 6 and all(c.world_from_cam[1, 2] > 0.95 for c in path)  # looking along +y
    orbit = path_cameras(ds, "orbit", ds.frame.center, 6)  # asked for: a circle through the patch
    assert len(orbit) == 6


def test_render_path_picks_orbit_for_real_captures_and_keeps_synth_orbits(tmp_path):
    make_llff(tmp_path / "llff")
    ds = load_dataset(tmp_path / "llff")
    got = path_cameras(ds, "auto", ds.frame.center, 8)
    want = orbit_path(ds.cameras, ds.frame, 8)
    assert all(np.allclose(a.world_from_cam, b.world_from_cam) for a, b in zip(got, want))
    synth = replace(ds, format="synth")
    got = path_cameras(synth, "auto", np.zeros(3), 8, size=10)
    want = orbit_cameras(ds.cameras, np.zeros(3), 8, 10)
    assert all(np.allclose(a.world_from_cam, b.world_from_cam) for a, b in zip(got, want))
    with pytest.raises(InputError, match="--path spiral"):
        path_cameras(replace(ds, bounds=None), "spiral", np.zeros(3), 8)
    assert math.isclose(path_cameras(ds, "spiral", np.zeros(3), 4)[0].fx, ds.cameras[0].fx)
