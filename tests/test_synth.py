"""``radiance synth``: the files it writes, determinism, depth, rigs and one-line errors (tiny renders)."""

from __future__ import annotations

import json
import math

import mitsuba as mi
import numpy as np
import OpenEXR
import pytest
from PIL import Image

from radiance import camera, synth
from radiance.camera import Camera
from radiance.cli import main
from scenes import SCENES

ARGS = ["--views", "3", "--test-views", "2", "--res", "32", "--spp", "4", "--seed", "7"]
NAMES = ["test_000", "test_001", "train_000", "train_001", "train_002"]


def read_exr(path) -> np.ndarray:
    """The one channel set of an EXR file: (H, W, 3) for RGB, (H, W) for a single channel."""
    with OpenEXR.File(str(path)) as f:
        (channel,) = f.channels().values()
        return np.asarray(channel.pixels)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "table"
    assert main(["synth", "table", str(out), *ARGS]) == 0
    return out


@pytest.mark.slow
def test_writes_every_file(dataset):
    files = sorted(p.relative_to(dataset).as_posix() for p in dataset.rglob("*") if p.is_file())
    expected = (["depth/" + n + ".exr" for n in NAMES] + [f"images/{n}.{e}" for n in NAMES for e in ("exr", "png")]
                + ["manifest.json", "poses_bounds.npy", "transforms.json", "transforms_test.json",
                   "transforms_train.json"])
    assert files == sorted(expected)
    assert not any(p.name.startswith(".") for p in dataset.parent.iterdir())  # no temp folder left


@pytest.mark.slow
def test_images_png_exr_and_depth_agree(dataset):
    for n in NAMES:
        png = Image.open(dataset / "images" / f"{n}.png")
        assert png.mode == "RGB" and png.size == (32, 32)
        linear = read_exr(dataset / "images" / f"{n}.exr")
        assert linear.shape == (32, 32, 3) and linear.dtype == np.float32
        np.testing.assert_array_equal(np.asarray(png), synth.srgb8(linear))  # PNG = EXR, sRGB-encoded
        depth = read_exr(dataset / "depth" / f"{n}.exr")
        assert depth.shape == (32, 32) and (depth > 0).mean() > 0.2 and (depth == 0).mean() > 0.1
        # Where a pixel and its 8 neighbours all miss, the image is the constant background: white.
        miss = depth == 0
        inner = miss[1:-1, 1:-1] & miss[:-2, 1:-1] & miss[2:, 1:-1] & miss[1:-1, :-2] & miss[1:-1, 2:]
        inner &= miss[:-2, :-2] & miss[:-2, 2:] & miss[2:, :-2] & miss[2:, 2:]
        assert inner.any() and np.all(np.asarray(png)[1:-1, 1:-1][inner] == 255)


@pytest.mark.slow
def test_metadata(dataset):
    man = json.loads((dataset / "manifest.json").read_text())
    assert man["scene"] == "table" and man["rig"] == "hemisphere" and man["seed"] == 7
    assert (man["width"], man["height"], man["spp"]) == (32, 32, 4) and man["background"] == [1.0, 1.0, 1.0]
    assert man["train"] == ["train_000.png", "train_001.png", "train_002.png"]
    assert man["test"] == ["test_000.png", "test_001.png"]
    assert man["bbox"] == [list(SCENES["table"].bbox[0]), list(SCENES["table"].bbox[1])]
    assert {"description", "integrator", "radiance_version"} <= set(man)
    rows = np.load(dataset / "poses_bounds.npy", allow_pickle=False)
    cams, bounds = camera.from_llff_rows(rows)
    meta = json.loads((dataset / "transforms.json").read_text())
    assert [f["file_path"] for f in meta["frames"]] == [f"images/{n}.png" for n in NAMES]
    for cam, frame in zip(cams, meta["frames"]):  # LLFF rows and transforms.json hold the same cameras
        got = camera.from_transforms_frame(meta, frame)
        np.testing.assert_allclose(got.world_from_cam, cam.world_from_cam, atol=1e-9)
        assert got.fx == pytest.approx(cam.fx) and (got.width, got.height) == (32, 32)
    assert np.all(bounds[:, 0] > 0) and np.all(bounds[:, 1] > bounds[:, 0])
    for split, members in (("train", NAMES[2:]), ("test", NAMES[:2])):
        part = json.loads((dataset / f"transforms_{split}.json").read_text())
        assert [f["file_path"] for f in part["frames"]] == [f"images/{n}.png" for n in members]


@pytest.mark.slow
def test_depth_points_lie_in_bbox_and_on_the_slab(dataset):
    # Unprojected depth pixels are surface points: inside the scene's box, many on the slab top z = -0.5.
    cams, _ = camera.from_llff_rows(np.load(dataset / "poses_bounds.npy", allow_pickle=False))
    lo, hi = np.asarray(SCENES["table"].bbox)
    on_slab = 0
    for cam, n in zip(cams, NAMES):
        depth = read_exr(dataset / "depth" / f"{n}.exr")
        v, u = np.nonzero(depth > 0)
        o, d = camera.pixel_rays(cam, u + 0.5, v + 0.5)
        p = o + d * (depth[v, u] / (d @ cam.world_from_cam[:3, 2]))[:, None]
        assert np.all(p > lo - 1e-3) and np.all(p < hi + 1e-3)
        on_slab += np.sum(np.abs(p[:, 2] + 0.5) < 1e-3)
    assert on_slab > 100


@pytest.mark.slow
def test_same_seed_same_bytes(dataset, tmp_path):
    again = tmp_path / "again"
    assert main(["synth", "table", str(again), *ARGS]) == 0
    for p in dataset.rglob("*"):
        twin = again / p.relative_to(dataset)
        if p.parent.name == "images" and p.suffix == ".exr":  # summed on two threads: equal to the last ulp or so
            np.testing.assert_allclose(read_exr(twin), read_exr(p), rtol=1e-6, atol=1e-9, err_msg=p.name)
        elif p.is_file():
            assert twin.read_bytes() == p.read_bytes(), p.name


@pytest.mark.slow
def test_rerun_replaces_dataset_and_seed_changes_images(dataset, tmp_path):
    out = tmp_path / "ds"
    args = ["synth", "table", str(out), "--views", "1", "--test-views", "0", "--res", "16", "--spp", "4"]
    assert main([*args, "--seed", "1"]) == 0
    first = (out / "images" / "train_000.png").read_bytes()
    assert main([*args, "--seed", "2"]) == 0  # an earlier synth dataset is replaced
    assert (out / "images" / "train_000.png").read_bytes() != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


@pytest.mark.slow
def test_rerun_over_a_dataset_holding_other_files_refuses_and_keeps_them(tmp_path, capsys):
    out = tmp_path / "ds"
    args = ["synth", "table", str(out), "--views", "1", "--test-views", "0", "--res", "8", "--spp", "4"]
    assert main(args) == 0
    (out / "run").mkdir()
    (out / "run" / "config.json").write_text("{}")  # a fit kept inside the dataset folder
    (out / "notes.txt").write_text("mine")
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main([*args, "--seed", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did not write" in err[0] and "notes.txt" in err[0] and "1 more" in err[0], err
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before  # nothing replaced or deleted
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]  # no temporary folder left


def test_depth_map_is_z_depth_of_a_known_plane():
    # A square at world y = 3 seen from the origin looking along +y: every hit has z-depth 3 (t varies).
    scene = mi.load_dict({"type": "scene", "plane": {
        "type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0, 3, 0]).rotate([1, 0, 0], 90)}})
    cam = Camera(camera.look_at([0, 0, 0], [0, 1, 0]), 10.0, 10.0, 10.0, 10.0, 20, 20)
    depth = synth.depth_map(scene, cam)
    # the square spans x, z in [-1, 1]: pixels within 10 * 1/3 = 3.3 px of the centre hit it
    np.testing.assert_allclose(depth[7:13, 7:13], 3.0, rtol=1e-5)
    assert depth[0, 0] == 0 and depth[19, 19] == 0


@pytest.mark.parametrize("rig", synth.RIGS)
def test_rigs_train_and_test_poses_differ_and_see_the_target(rig):
    target = np.array([0.0, 0.0, 0.2])
    train = synth.rig_poses(rig, 12, 4.0, target, "train", seed=3)
    test = synth.rig_poses(rig, 4, 4.0, target, "test", seed=3)
    assert len(train) == 12 and len(test) == 4
    centres = lambda poses: np.array([m[:3, 3] for m in poses])  # noqa: E731
    gap = np.linalg.norm(centres(train)[:, None] - centres(test)[None], axis=-1)
    assert gap.min() > 1e-3 and len({tuple(np.round(c, 6)) for c in centres(train)}) == 12
    for m in train + test:
        cam = Camera(m, 100.0, 100.0, 100.0, 100.0, 200, 200)
        u, v, z = camera.project(cam, target[None])
        assert 0 < u[0] < 200 and 0 < v[0] < 200 and z[0] > 3.0
        assert m[2, 3] > target[2]  # above the object: the slab hides what lies below
    again = synth.rig_poses(rig, 12, 4.0, target, "train", seed=3)
    assert all(np.array_equal(a, b) for a, b in zip(train, again))


def test_hemisphere_rig_changes_with_seed():
    a = synth.rig_poses("hemisphere", 4, 4.0, [0, 0, 0], "train", seed=0)
    b = synth.rig_poses("hemisphere", 4, 4.0, [0, 0, 0], "train", seed=1)
    assert not np.allclose(a[0], b[0])


@pytest.mark.slow
def test_scenes_fit_their_bounding_boxes():
    assert len(SCENES) >= 3
    for spec in SCENES.values():  # a room's walls (its surroundings) lie outside the box on purpose
        bbox = mi.load_dict({k: v for k, v in spec.build().items() if k not in spec.surroundings}).bbox()
        lo, hi = np.asarray(spec.bbox)
        assert np.all(np.array(bbox.min) >= lo - 1e-4) and np.all(np.array(bbox.max) <= hi + 1e-4), spec.name
        assert np.all(hi - lo <= 2.0 + 1e-6) and spec.spp >= 4 and spec.spp == 4 ** round(math.log(spec.spp, 4))


@pytest.mark.slow
def test_scenes_background_is_the_recorded_colour():
    # A camera above the scene looking up sees only the environment: the recorded sRGB background.
    for spec in (s for s in SCENES.values() if s.background is not None):  # not a room: no one colour
        cam = Camera(camera.look_at([0, 0, 3], [0, 0, 10], up=[0, 1, 0]), 8.0, 8.0, 4.0, 4.0, 8, 8)
        scene = synth.load_scene(spec, cam, 4)
        img = synth.render_view(scene, mi.traverse(scene), cam, seed=0)
        expected = np.broadcast_to(np.round(np.asarray(spec.background) * 255), img.shape)
        np.testing.assert_array_equal(synth.srgb8(img), expected, spec.name)


def test_list_names_the_scenes(capsys):
    assert main(["synth", "--list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) >= 3 and {line.split()[0] for line in lines} >= {"table", "glossy", "thin"}


@pytest.mark.parametrize("argv,message", [
    (["synth", "nosuchscene", "OUT"], "table, glossy, thin"),
    (["synth", "table", "OUT", "--spp", "100"], "power of 4"),
    (["synth", "table", "OUT", "--spp", "1"], "power of 4"),
    (["synth", "table", "OUT", "--views", "0"], "--views"),
    (["synth", "table"], "SCENE and OUT"),
])
def test_bad_arguments_exit_2_with_one_line(argv, message, tmp_path, capsys):
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_unwritable_out_exits_2_naming_the_folder(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    out = blocker / "ds"  # its parent is a file: the folder cannot be made (root or not)
    assert main(["synth", "table", str(out), *ARGS]) == 2
    err = capsys.readouterr().err
    assert str(out) in err and err.count("\n") == 1


@pytest.mark.slow
def test_failure_leaves_no_partial_dataset(tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(synth, "write_metadata", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        main(["synth", "table", str(tmp_path / "ds"), "--views", "1", "--test-views", "0", "--res", "8",
              "--spp", "4"])
    assert list(tmp_path.iterdir()) == []


def test_near_far_percentiles_and_bbox_fallback():
    cam = Camera(camera.look_at([0, -4, 0], [0, 0, 0]), 10.0, 10.0, 10.0, 10.0, 20, 20)
    depth = np.zeros((20, 20))
    depth[5:15, 5:15] = np.linspace(2.0, 3.0, 100).reshape(10, 10)
    near, far = synth.near_far(depth, cam, ((-1, -1, -1), (1, 1, 1)))
    assert near == pytest.approx(2.0, abs=2e-3) and far == pytest.approx(3.0, abs=2e-3)
    # no geometry in view: the z-range of the box [-1, 1]^3 seen from 4 units away
    assert synth.near_far(np.zeros((20, 20)), cam, ((-1, -1, -1), (1, 1, 1))) == (3.0, 5.0)
