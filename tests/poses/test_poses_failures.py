"""`radiance poses` when things go wrong between or during runs: a photo replaced in place, a disk that
fills up (a small tmpfs, where this process may mount one), a COLMAP stage that fails on good photos.

Each SfM run poses 6 downscaled beer photos (360x640, sequential matching): seconds on 2 cores.
"""

import hashlib
import json
import shutil
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
from PIL import Image

from radiance.errors import InputError, StageError
from radiance.poses import PosesOptions, load_sparse_model, run_poses

from builders import BEER, small_beer

pytestmark = [pytest.mark.skipif(not BEER.is_dir(), reason="beer photos not available"), pytest.mark.slow,
              pytest.mark.colmap]
SEQUENTIAL = PosesOptions(matcher="sequential")


def digest(folder: Path) -> dict:
    return {p.name: hashlib.sha1(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "radiance.cli", *map(str, args)], capture_output=True, text=True)


def test_photo_replaced_in_place_by_a_rotated_one_is_never_written(tmp_path):
    photos, scene = tmp_path / "photos", tmp_path / "scene"
    names = small_beer(photos, range(0, 12, 2))
    assert run_cli("poses", photos, "--out", scene, "--matcher", "sequential").returncode == 0
    replaced = photos / names[3]
    with Image.open(replaced) as im:  # the same view stored sideways, with the EXIF tag that turns it back
        exif = Image.Exif()
        exif[0x0112] = 6
        im.transpose(Image.Transpose.ROTATE_90).save(tmp_path / "rotated.jpg", quality=92, exif=exif)
    inode = replaced.stat().st_ino
    shutil.copyfile(tmp_path / "rotated.jpg", replaced)  # like `cp rotated.jpg photos/...`: the same inode
    assert replaced.stat().st_ino == inode == (scene / "colmap" / "input" / names[3]).stat().st_ino  # linked
    before = digest(photos)
    proc = run_cli("poses", photos, "--out", scene, "--matcher", "sequential")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert digest(photos) == before  # the upright copy was written through the link, over the photo
    assert replaced.read_bytes() == (tmp_path / "rotated.jpg").read_bytes()
    with Image.open(scene / "images" / names[3]) as im, Image.open(scene / "images" / names[0]) as first:
        assert im.size == first.size and im.height > im.width  # posed upright, like the others


# ---------------------------------------------------------------- a full disk

@pytest.fixture
def small_disk(tmp_path):
    """An 8 MiB tmpfs at tmp_path/disk, to fill up; skipped where this process may not mount one."""
    disk = tmp_path / "disk"
    disk.mkdir()
    try:
        proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(disk)], capture_output=True,
                              text=True)
    except FileNotFoundError:
        pytest.skip("no mount command: cannot make a small disk to fill up")
    if proc.returncode:
        pytest.skip(f"cannot mount a small tmpfs to fill up (needs root): {proc.stderr.strip()}")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], check=False)


def fill(disk: Path, leave: int) -> None:
    """Fill ``disk`` with disk/filler until about ``leave`` bytes are free."""
    free = shutil.disk_usage(disk).free
    with open(disk / "filler", "wb") as fh:
        fh.write(b"\0" * max(0, free - leave))


def leftovers(scene: Path) -> list[str]:
    """Temporary files a failed run left: atomic-write temporaries, COLMAP's undistortion scratch folder,
    a half-made database."""
    return sorted(str(p) for p in scene.rglob("*") if ".tmp-" in p.name or p.name in ("undistorted",
                                                                                      "database.db-wal"))


def dangling_records(scene: Path) -> list[str]:
    """Records (stages.json entries, pose files) that name a file that is not there."""
    bad = []
    meta = scene / "transforms.json"
    if meta.is_file():
        bad += [f["file_path"] for f in json.loads(meta.read_text())["frames"] if not (scene / f["file_path"]).is_file()]
    done = json.loads((scene / "colmap" / "stages.json").read_text()) if (scene / "colmap" / "stages.json").is_file() \
        else {}
    needs = {"features": ["colmap/database.db"], "undistort": ["sparse/0/images.bin", "images"],
             "write": ["poses_bounds.npy", "transforms.json", "images_2", "images_4", "images_8"]}
    bad += [f"{stage}: {f}" for stage, files in needs.items() if stage in done for f in files
            if not (scene / f).exists()]
    if "map" in done:
        bad += [m["dir"] for m in done["map"]["result"]["models"] if not Path(m["dir"]).is_dir()]
    return bad


def assert_disk_full(exc: InputError, disk: Path) -> None:
    assert str(exc).startswith("the disk is full: could not write ") and str(disk) in str(exc), exc
    assert "\n" not in str(exc)


def test_full_disk_in_a_colmap_stage_ends_in_one_line_and_leaves_no_trace(small_disk, tmp_path):
    photos, scene = tmp_path / "photos", small_disk / "scene"
    small_beer(photos, range(0, 12, 2))
    fill(small_disk, 700_000)  # room for the photos' working copies, not for COLMAP's database
    proc = run_cli("poses", photos, "--out", scene, "--matcher", "sequential")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert line.startswith("radiance poses: error: the disk is full: could not write ") and str(scene) in line
    assert leftovers(scene) == [] and dangling_records(scene) == []
    (small_disk / "filler").unlink()
    first = run_poses(photos, scene, SEQUENTIAL)  # room again: the same command finishes
    assert len(first.names) == 6 and dangling_records(scene) == []
    fill(small_disk, 50_000)  # full again while another seed maps anew and undistorts into the scene
    with pytest.raises(InputError) as info:
        run_poses(photos, scene, replace(SEQUENTIAL, seed=1))
    assert_disk_full(info.value, small_disk)
    assert leftovers(scene) == [] and dangling_records(scene) == []
    assert load_sparse_model(scene / "sparse" / "0").names == sorted(p.name for p in (scene / "images").iterdir())


def test_a_stage_child_silent_on_a_full_disk_is_stopped_and_one_on_a_free_disk_waited_for(small_disk, monkeypatch):
    """COLMAP's undistorter can wait forever once a write fails on a full disk: the runner stops a child
    that stays silent for STALL_SECONDS while the disk is full, and reports the full disk."""
    from radiance.poses import stage_runner

    monkeypatch.setattr(stage_runner, "STALL_SECONDS", 0.5)
    quiet = [sys.executable, "-c", "import time; print('started', flush=True); time.sleep(3)"]
    assert stage_runner._follow(quiet, small_disk / "log.txt", "undistort", 1, None)[::2] == (0, False)
    fill(small_disk, 50_000)
    stuck = [sys.executable, "-c", "import time; print('started', flush=True); time.sleep(600)"]
    t0 = time.monotonic()
    rc, tail, disk_full = stage_runner._follow(stuck, small_disk / "log.txt", "undistort", 1, None)
    assert disk_full and rc != 0 and tail == ["started"] and time.monotonic() - t0 < 60


def test_full_disk_while_writing_the_dataset_keeps_old_or_new_never_half(small_disk, tmp_path):
    photos, scene = tmp_path / "photos", small_disk / "scene"
    names = small_beer(photos, range(0, 12, 2))
    run_poses(photos, scene, SEQUENTIAL)
    for f in (2, 4, 8):  # the write stage must run again; its PNGs no longer fit
        shutil.rmtree(scene / f"images_{f}")
    (scene / "poses_bounds.npy").unlink()
    fill(small_disk, 50_000)
    with pytest.raises(InputError) as info:
        run_poses(photos, scene, SEQUENTIAL)
    assert_disk_full(info.value, small_disk)
    assert "images_" in str(info.value)  # where: the PNG that did not fit
    assert leftovers(scene) == [] and dangling_records(scene) == []
    assert not any((scene / f).exists() for f in ("images_2", "images_4", "images_8", "poses_bounds.npy",
                                                  "transforms.json"))
    (small_disk / "filler").unlink()
    again = run_poses(photos, scene, SEQUENTIAL)
    assert [s for s, _ in again.stage_seconds] == ["read", "write"]
    assert sorted(p.stem for p in (scene / "images_8").iterdir()) == [Path(n).stem for n in names]
    assert dangling_records(scene) == []


# ---------------------------------------------------------------- a stage that fails on good photos

def test_stage_that_fails_on_good_photos_raises_stage_error_naming_stage_and_log(tmp_path):
    photos, scene = tmp_path / "photos", tmp_path / "scene"
    small_beer(photos, range(0, 12, 2))
    run_poses(photos, scene, SEQUENTIAL)
    (scene / "colmap" / "database.db").write_bytes(b"not a database" * 64)  # COLMAP's working file, broken
    with pytest.raises(StageError) as info:
        run_poses(photos, scene, replace(SEQUENTIAL, matcher="exhaustive"))  # features reused, matching again
    msg = str(info.value)
    assert "COLMAP's matching stage failed" in msg and str(scene / "colmap" / "log.txt") in msg and "\n" not in msg
    assert isinstance(info.value.__cause__, subprocess.CalledProcessError)
    assert "match" not in json.loads((scene / "colmap" / "stages.json").read_text())
    forced = run_poses(photos, scene, replace(SEQUENTIAL, force=True))  # what the message suggests
    assert len(forced.names) == 6
