"""What `radiance poses` refuses before any COLMAP work, and how it stages photos: it never writes into
its input or onto someone else's files, refuses a decompression bomb in one line, skips unreadable photos
by name, and never writes through a link to an input. No structure-from-motion runs here."""

import hashlib
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from radiance.errors import InputError
from radiance.poses import PosesOptions, run_poses
from radiance.poses import photos as intake
from radiance.poses.scene_folder import check_scene

from builders import noise_photo


def tree(folder: Path) -> dict:
    """relative path -> sha1 of every file under ``folder`` (folders as None): what a check must not change."""
    return {str(p.relative_to(folder)): hashlib.sha1(p.read_bytes()).hexdigest() if p.is_file() else None
            for p in sorted(folder.rglob("*"))}


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "radiance.cli", *map(str, args)], capture_output=True, text=True)


def one_error_line(proc, command="poses") -> str:
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[-1].startswith(f"radiance {command}: error:"), proc.stderr
    return lines[-1]


@pytest.fixture
def photos(tmp_path):
    folder = tmp_path / "photos"
    folder.mkdir()
    for k in range(6):
        noise_photo(folder / f"{k:04d}.jpg", k, size=(48, 64))
    return folder


def bomb_png(path: Path, w=30000, h=30000):
    """A valid PNG header declaring w x h RGB pixels, with almost no data: Pillow refuses to decode it."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b""))


def test_out_that_is_or_is_inside_the_photo_folder_is_refused_and_nothing_written(photos):
    before = tree(photos)
    for out in (photos, photos / "scene", photos / "a" / "b"):
        with pytest.raises(InputError, match="photo folder"):
            run_poses(photos, out, PosesOptions(matcher="sequential"))
        assert tree(photos) == before
    line = one_error_line(run_cli("poses", photos, "--out", photos))
    assert "is the photo folder" in line and "never writes into its input" in line
    assert tree(photos) == before


def test_photos_inside_what_poses_rewrites_are_refused(tmp_path):
    scene = tmp_path / "scene"
    for sub in ("colmap/input", "sparse/0", "images/raw", "images_2"):
        inside = scene / sub
        inside.mkdir(parents=True)
        for k in range(5):
            noise_photo(inside / f"{k}.jpg", k, size=(48, 64))
        before = tree(tmp_path)
        with pytest.raises(InputError, match="which radiance poses rewrites"):
            run_poses(inside, scene, PosesOptions(force=True))
        assert tree(tmp_path) == before


def test_out_holding_someone_elses_files_is_refused_even_with_force(photos, tmp_path):
    theirs = tmp_path / "theirs"
    (theirs / "sparse" / "0").mkdir(parents=True)
    (theirs / "sparse" / "0" / "cameras.bin").write_bytes(b"their model")
    (theirs / "notes.txt").write_text("their notes")
    before = tree(theirs)
    for force in (False, True):
        with pytest.raises(InputError, match="did not write"):
            run_poses(photos, theirs, PosesOptions(force=force))
        assert tree(theirs) == before
    line = one_error_line(run_cli("poses", photos, "--out", theirs, "--force"))
    assert "notes.txt, sparse" in line and "choose a new or empty --out" in line
    assert tree(theirs) == before
    images = tmp_path / "llff"  # someone's images/ but PHOTOS elsewhere: named, with the in-place hint
    (images / "images").mkdir(parents=True)
    with pytest.raises(InputError, match="as PHOTOS to pose those photos in place"):
        run_poses(photos, images)
    llff = tmp_path / "llff2"  # in place, but beside LLFF's own pose file: not replaced
    for k in range(5):
        (llff / "images").mkdir(parents=True, exist_ok=True)
        noise_photo(llff / "images" / f"{k}.jpg", k, size=(48, 64))
    (llff / "poses_bounds.npy").write_bytes(b"theirs")
    with pytest.raises(InputError, match=r"\(poses_bounds.npy\)"):
        run_poses(llff / "images", llff)


def test_scene_folder_accepts_new_empty_own_and_in_place_folders(photos, tmp_path):
    assert check_scene(photos, tmp_path / "new" / "scene") is False
    assert not (tmp_path / "new").exists()  # checking creates nothing
    run_state = tmp_path / "run"  # what `radiance run` writes before it calls poses, and hidden files
    run_state.mkdir()
    (run_state / "run_state.json").write_text("{}")
    (run_state / ".radiance.lock").write_text("")
    assert check_scene(photos, run_state) is False
    ours = tmp_path / "ours"
    (ours / "colmap").mkdir(parents=True)
    (ours / "colmap" / "stages.json").write_text("{}")
    (ours / "notes.txt").write_text("added later by the user: kept, not refused")
    assert check_scene(photos, ours) is False
    beside = tmp_path / "capture"  # capture/photos --out capture: the outputs go beside the photos
    (beside / "photos").mkdir(parents=True)
    assert check_scene(beside / "photos", beside) is False
    (tmp_path / "llff" / "images").mkdir(parents=True)
    assert check_scene(tmp_path / "llff" / "images", tmp_path / "llff") is True  # posed in place
    (beside / "images").mkdir()  # but photos/ is not the input now: someone else's
    with pytest.raises(InputError, match=r"holds files radiance poses did not write \(photos\)"):
        check_scene(beside / "images", beside)


def test_decompression_bomb_is_refused_in_one_line_naming_it(photos, tmp_path):
    bomb_png(photos / "zz_bomb.png")
    with pytest.raises(InputError, match=r"zz_bomb.png declares 900000000 pixels.*decompression bomb"):
        run_poses(photos, tmp_path / "scene")
    assert not (tmp_path / "scene").exists()
    line = one_error_line(run_cli("poses", photos, "--out", tmp_path / "scene"))
    assert str(photos / "zz_bomb.png") in line
    line = one_error_line(run_cli("run", photos, "--out", tmp_path / "scene2", "--no-progress"), "run")
    assert str(photos / "zz_bomb.png") in line and "decompression bomb" in line


def test_unreadable_photos_are_skipped_with_a_reason(tmp_path):
    good = tmp_path / "good.jpg"
    noise_photo(good, 0, size=(48, 64))
    (tmp_path / "empty.jpg").write_bytes(b"")
    (tmp_path / "text.jpg").write_text("not a photo")
    Image.open(good).save(tmp_path / "gif.jpg", format="GIF")
    buf = tmp_path / "whole.png"
    Image.open(good).save(buf)
    (tmp_path / "cut.png").write_bytes(buf.read_bytes()[: buf.stat().st_size // 2])
    files = [tmp_path / n for n in ("cut.png", "empty.jpg", "gif.jpg", "good.jpg", "text.jpg", "whole.png")]
    photos, skipped = intake.read_photos(files)
    assert [p.name for p in photos] == ["good.jpg", "whole.png"]
    reasons = dict(skipped)
    assert reasons["empty.jpg"] == "an empty file" and reasons["text.jpg"] == "not an image"
    assert reasons["gif.jpg"] == "a GIF file, not JPEG or PNG" and "truncated" in reasons["cut.png"]


def rotated_png(path: Path, seed: int) -> np.ndarray:
    """A PNG stored sideways with EXIF orientation 6; returns its stored pixels."""
    pixels = np.random.default_rng(seed).integers(0, 255, (40, 30, 3), dtype=np.uint8)
    exif = Image.Exif()
    exif[0x0112] = 6
    Image.fromarray(pixels).save(path, exif=exif)
    return pixels


def test_staged_copy_never_writes_through_a_link_to_an_input(tmp_path):
    # an earlier run staged photo.png as a hard link; the user then replaced it in place (same inode) by a
    # photo with an EXIF rotation: staging the upright copy wrote through the link, over the user's photo
    src = tmp_path / "photo.png"
    pixels = rotated_png(src, 0)
    staged = tmp_path / "input" / "photo.png"
    staged.parent.mkdir()
    staged.hardlink_to(src)
    before = src.read_bytes()
    intake.stage_working_copy(intake.open_photo(src), staged)
    assert src.read_bytes() == before
    assert staged.stat().st_ino != src.stat().st_ino
    np.testing.assert_array_equal(np.asarray(Image.open(staged)), np.rot90(pixels, k=-1))
    # a symlink to someone else's file in the staging folder is replaced, not written through
    other = tmp_path / "other.png"
    other.write_bytes(b"someone else's file")
    noise_photo(tmp_path / "plain.png", 1, size=(30, 40))
    for photo in (src, tmp_path / "plain.png"):
        staged = tmp_path / "input" / photo.name
        staged.unlink(missing_ok=True)
        staged.symlink_to(other)
        intake.stage_working_copy(intake.open_photo(photo), staged)
        assert other.read_bytes() == b"someone else's file" and not staged.is_symlink()
    dangling = tmp_path / "input" / "plain.png"  # a dangling link: a copy would have followed it
    dangling.unlink()
    dangling.symlink_to(tmp_path / "nowhere.png")
    intake.stage_working_copy(intake.open_photo(tmp_path / "plain.png"), dangling)
    assert not (tmp_path / "nowhere.png").exists() and not dangling.is_symlink()
