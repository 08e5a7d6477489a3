"""`radiance poses` on tiny real inputs: a handful of downscaled beer photos plus bad files.

Each SfM run here takes a few seconds on 2 cores (360x640 photos, sequential matching).
"""

import hashlib
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from radiance.errors import InputError
from radiance.poses import PosesOptions, format_summary, run_poses
from radiance.poses import model as colmap_model

from builders import BEER, noise_photo, small_beer

pytestmark = [pytest.mark.skipif(not BEER.is_dir(), reason="beer photos not available"), pytest.mark.slow,
              pytest.mark.colmap]


def digest(folder: Path) -> dict:
    return {p.name: hashlib.sha1(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "radiance.cli", *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def poses_run(tmp_path_factory):
    """8 good photos (one stored sideways with an EXIF rotation), a truncated JPEG and a .txt, run through
    the CLI in a child process that then writes a PNG (pycolmap imported before Pillow breaks PNG writing)."""
    root = tmp_path_factory.mktemp("poses")
    photos = root / "photos"
    names = small_beer(photos, range(0, 16, 2))
    rotated = photos / names[3]
    with Image.open(rotated) as im:
        exif = Image.Exif()
        exif[0x0112] = 6  # stored turned 90 degrees counter-clockwise; display rotates it back
        im.transpose(Image.Transpose.ROTATE_90).save(rotated, quality=92, exif=exif)
    data = (photos / names[0]).read_bytes()
    (photos / "broken.jpg").write_bytes(data[: len(data) // 3])
    (photos / "notes.txt").write_text("not a photo")
    before = digest(photos)
    scene = root / "scene"
    code = ("import sys; from radiance.cli import main; rc = main(sys.argv[1:-1]);"
            "assert 'pycolmap' not in sys.modules, 'pycolmap entered the user process';"
            "import numpy as np, PIL.Image; PIL.Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(sys.argv[-1]);"
            "sys.exit(rc)")
    png = root / "after.png"
    proc = subprocess.run([sys.executable, "-c", code, "poses", photos, "--out", scene, "--matcher",
                           "sequential", str(png)], capture_output=True, text=True)
    return root, photos, scene, names, before, proc, png


def test_poses_writes_a_consistent_dataset(poses_run):
    root, photos, scene, names, before, proc, png = poses_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert digest(photos) == before  # inputs untouched
    assert "broken.jpg" in proc.stderr and "unreadable" in proc.stderr
    assert "registered:     8 of 8" in proc.stdout
    for f in ("cameras.bin", "images.bin", "points3D.bin"):
        assert (scene / "sparse" / "0" / f).is_file()
    model = colmap_model.load_sparse_model(scene / "sparse" / "0")
    assert model.names == names
    assert sorted(p.name for p in (scene / "images").iterdir()) == names
    for f in (2, 4, 8):
        assert sorted(p.stem for p in (scene / f"images_{f}").iterdir()) == [Path(n).stem for n in names]
    rows = np.load(scene / "poses_bounds.npy", allow_pickle=False)
    np.testing.assert_allclose(rows, colmap_model.llff_poses_bounds(model))
    assert rows.shape == (8, 17) and np.all(rows[:, 15] > 0) and np.all(rows[:, 16] > rows[:, 15])
    w, h = model.cameras[0].width, model.cameras[0].height
    assert h > w  # portrait, the EXIF-rotated photo included
    with Image.open(scene / "images" / names[3]) as im:
        assert im.size == (w, h)
    import json

    meta = json.loads((scene / "transforms.json").read_text())
    assert [f["file_path"] for f in meta["frames"]] == [f"images/{n}" for n in names]
    assert colmap_model.consecutive_rotation_jumps(model.cameras).max() < 60


def test_process_that_ran_poses_can_write_png(poses_run):
    *_, proc, png = poses_run
    assert proc.returncode == 0
    with Image.open(png) as im:
        assert im.size == (8, 8)


def test_rerun_reuses_stages_and_force_restarts(poses_run):
    root, photos, scene, names, *_ = poses_run
    opts = PosesOptions(matcher="sequential")
    again = run_poses(photos, scene, opts)
    assert [s for s, _ in again.stage_seconds] == ["read"]  # nothing changed: every stage reused
    assert again.names == tuple(names) and again.skipped[0][0] == "broken.jpg"
    assert again.ignored == ("notes.txt",)
    from dataclasses import replace

    forced = run_poses(photos, scene, replace(opts, force=True))
    assert [s for s, _ in forced.stage_seconds] == ["read", "features", "match", "map", "undistort", "write"]
    assert len(forced.names) == 8
    exhaustive = replace(opts, matcher="exhaustive")  # guided by default
    assert [s for s, _ in run_poses(photos, scene, exhaustive).stage_seconds][1] == "match"
    guided = verified_inliers(scene)
    unguided = run_poses(photos, scene, replace(exhaustive, guided=False))
    assert [s for s, _ in unguided.stage_seconds] == ["read", "match", "map", "undistort", "write"]
    plain = verified_inliers(scene)  # every pair matched again, unguided: fewer matches kept
    both = set(plain) & set(guided)  # (RANSAC may decide a borderline pair either way)
    assert len(both) >= 0.8 * len(guided)
    assert sum(plain[p] for p in both) < sum(guided[p] for p in both)

def verified_inliers(scene: Path) -> dict[int, int]:
    """pair id -> inlier matches of every verified pair in the scene's COLMAP database (sqlite, no pycolmap)."""
    import sqlite3
    from contextlib import closing

    with closing(sqlite3.connect(scene / "colmap" / "database.db")) as db:
        return {pid: n for pid, n in db.execute("select pair_id, rows from two_view_geometries where rows > 0")}


def test_bad_inputs_fail_before_any_work(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    few = tmp_path / "few"
    small_beer(few, range(3), size=(90, 160))
    sizes = tmp_path / "sizes"
    small_beer(sizes, range(5), size=(90, 160))
    with Image.open(sizes / "0004.jpg") as im:
        im.resize((100, 160)).save(sizes / "0004.jpg")
    (tmp_path / "file").write_text("x")
    cases = [(empty, tmp_path / "s1", "empty"), (few, tmp_path / "s2", "only 3 photos"),
             (sizes, tmp_path / "s3", "0004.jpg (100x160)"), (sizes, tmp_path / "file" / "s4", "cannot write"),
             (tmp_path / "nope", tmp_path / "s5", "not a folder")]
    for photos, scene, message in cases:
        proc = run_cli("poses", photos, "--out", scene)
        assert proc.returncode == 2, (photos, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert message in lines[-1] and lines[-1].startswith("radiance poses: error:"), proc.stderr
        assert not (scene / "colmap").exists()


def test_unplaceable_photos_are_named_and_left_out(tmp_path):
    photos = tmp_path / "photos"
    names = small_beer(photos, range(0, 16, 2))
    noise_photo(photos / "zz_noise_a.jpg", 1)
    noise_photo(photos / "zz_noise_b.jpg", 2)
    r = run_poses(photos, tmp_path / "scene", PosesOptions(matcher="sequential"))
    assert r.names == tuple(names)
    assert set(r.unregistered) == {"zz_noise_a.jpg", "zz_noise_b.jpg"}
    assert "zz_noise_a.jpg" in format_summary(r)
    assert sorted(p.name for p in (tmp_path / "scene" / "images").iterdir()) == names
    assert np.load(tmp_path / "scene" / "poses_bounds.npy", allow_pickle=False).shape == (8, 17)


def test_too_few_registered_stops_and_names_failures(tmp_path):
    photos = tmp_path / "photos"
    small_beer(photos, range(0, 10, 2))
    for k in range(5):
        noise_photo(photos / f"noise_{k}.jpg", 10 + k)
    with pytest.raises(InputError, match=r"only \d of 10 photos.*noise_0.jpg.*blur"):
        run_poses(photos, tmp_path / "scene", PosesOptions(matcher="sequential"))


def test_separate_models_keep_the_largest_and_name_the_rest(tmp_path):
    # 30 frames of the walk plus 12 renders of another scene (the upper orbit ring of `radiance synth
    # table`, cropped to the same portrait size): two unconnected models; the walk is the larger one.
    # The run needs 60% of the 42 (26) placed: with 24 frames the margin was two, and a fresh clone once
    # placed 21 of them (frames 21-23 left out).
    from radiance import backend

    backend.use_variant("cpu")
    from radiance import synth

    photos = tmp_path / "photos"
    main = small_beer(photos, range(30), size=(270, 480), prefix="a_")
    synth.synthesize("table", str(tmp_path / "synth"), views=24, test_views=0, res=480, spp=4, rig="orbit")
    other = []
    for p in sorted((tmp_path / "synth" / "images").glob("*.png"))[1::2]:
        with Image.open(p) as im:
            im.convert("RGB").crop((105, 0, 375, 480)).save(photos / f"b_{p.stem}.jpg", quality=92)
        other.append(f"b_{p.stem}.jpg")
    r = run_poses(photos, tmp_path / "scene", PosesOptions(matcher="sequential"))
    assert set(r.names) <= set(main) and len(r.names) >= 26
    # COLMAP may also split the walk (CI once got a second walk model sharing frames with the first): every
    # separate model names only photos the kept one lacks, and the other scene forms one model of its own
    assert all(not set(m) & set(r.names) for m in r.other_models)
    with_other = [k for k, m in enumerate(r.other_models) if set(m) & set(other)]
    assert len(with_other) == 1
    k = with_other[0]
    assert set(r.other_models[k]) <= set(other) and len(r.other_models[k]) >= 3
    assert set(r.unregistered) == set(main + other) - set(r.names)
    summary = format_summary(r)
    assert f"separate model {k + 1}" in summary and r.other_models[k][0] in summary
    assert sorted(p.name for p in (tmp_path / "scene" / "images").iterdir()) == list(r.names)


def test_imgs2poses_script_poses_scene_images_in_place(tmp_path):
    scene = tmp_path / "scene"
    names = small_beer(scene / "images", range(0, 12, 2))
    before = digest(scene / "images")
    script = Path(__file__).resolve().parents[2] / "scripts" / "imgs2poses.py"
    proc = subprocess.run([sys.executable, str(script), str(scene), "--match_type", "sequential_matcher"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert digest(scene / "images") == before
    rows = np.load(scene / "poses_bounds.npy", allow_pickle=False)
    assert rows.shape == (6, 17)
    np.testing.assert_allclose(rows[:, 4], 640) and np.testing.assert_allclose(rows[:, 9], 360)
    assert colmap_model.read_sparse_model(scene / "sparse" / "0")[0] == names


def test_per_image_camera_gives_each_photo_its_own_intrinsics(tmp_path):
    photos = tmp_path / "photos"
    names = small_beer(photos, range(0, 16, 2))
    scene = tmp_path / "scene"
    proc = run_cli("poses", photos, "--out", scene, "--matcher", "sequential", "--per-image-camera")
    assert proc.returncode == 0, proc.stderr[-2000:]
    sparse = scene / "sparse" / "0"
    assert len(colmap_model._read_cameras_bin(sparse / "cameras.bin")) == len(names)
    assert len({cam for _, cam, *_ in colmap_model._read_images_bin(sparse / "images.bin")}) == len(names)
    from radiance.data import load_dataset

    ds = load_dataset(scene)
    focals = np.array([c.fx for c in ds.cameras])
    assert len(ds.cameras) == len(names) and np.ptp(focals) > 0  # refined per photo, not shared
