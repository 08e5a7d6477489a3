"""Photos in: the files of a capture folder, each opened once (size after EXIF orientation), checked, and
copied upright into the working folder COLMAP reads. Inputs are never modified."""

from __future__ import annotations

import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import PIL.Image
import PIL.ImageOps

from radiance.errors import InputError
from radiance.files import atomic_path
from radiance.poses.progress import StageBar

IMAGE_EXTS = {".jpg", ".jpeg", ".png"}  # what Pillow and COLMAP both read; other files are ignored
VIDEO_EXTS = {".mp4", ".mov", ".m4v", ".avi", ".mkv", ".webm"}  # taken instead of a folder (poses.video)
FORMATS = ("JPEG", "MPO", "PNG")  # what the file holds, whatever its name says (MPO: a phone's JPEG)
MIN_PHOTOS = 5  # below this SfM has nothing to triangulate from; refused before any work


@dataclass(frozen=True)
class Photo:
    """One usable input photo: name (file name), path, (width, height) after EXIF orientation."""

    name: str
    path: Path
    size: tuple[int, int]
    orientation: int


def list_photo_files(photos_dir) -> tuple[list[Path], list[str]]:
    """(image files sorted by name, names of ignored non-image files) in ``photos_dir``, or InputError."""
    d = Path(photos_dir)
    if d.is_file():
        raise InputError(f"{d} is neither a folder of photos nor a video ({', '.join(sorted(VIDEO_EXTS))}); pass "
                         f"the folder that holds the photos, or the video")
    if not d.is_dir():
        raise InputError(f"{d} is not a folder; pass the folder that holds the photos")
    files = sorted(p for p in d.iterdir() if p.is_file() and not p.name.startswith("."))
    images = [p for p in files if p.suffix.lower() in IMAGE_EXTS]
    ignored = [p.name for p in files if p.suffix.lower() not in IMAGE_EXTS]
    if not images:
        raise InputError(f"{d} holds no JPEG or PNG photos" + (f" (only {', '.join(ignored[:3])}...)"
                                                                 if ignored else " (it is empty)")
                         + "; point it at the folder of photos")
    if len(images) < MIN_PHOTOS:
        raise InputError(f"{d} holds only {len(images)} photos; structure-from-motion needs at least "
                         f"{MIN_PHOTOS} overlapping photos (50+ all around the object is typical)")
    return images, ignored


def open_photo(path: Path) -> Photo:
    """Decode ``path`` fully (catching truncated files) and read its EXIF orientation.

    Raises OSError (or SyntaxError / ValueError, Pillow's words for some broken files) if it is no
    readable JPEG or PNG, and PIL.Image.DecompressionBombError if it declares more pixels than Pillow
    decodes."""
    with PIL.Image.open(path) as im:
        if im.format not in FORMATS:
            raise OSError(f"a {im.format} file, not JPEG or PNG")
        orientation = int(im.getexif().get(0x0112, 1) or 1)
        im.load()
        w, h = im.size
    if orientation in (5, 6, 7, 8):  # 90-degree turns swap width and height
        w, h = h, w
    return Photo(path.name, path, (w, h), orientation)


def read_photos(files: list[Path]) -> tuple[list[Photo], list[tuple[str, str]]]:
    """Open every file (progress bar ``reading``): (photos, (name, why) of each unreadable file skipped).

    A file that declares more pixels than Pillow decodes (a damaged file or a decompression bomb) is
    refused with an InputError naming it: decoding it would exhaust memory, and skipping it would hide
    a broken capture."""
    photos, skipped = [], []
    with StageBar(len(files), "reading") as bar:
        for i, f in enumerate(files):
            try:
                photos.append(open_photo(f))
            except PIL.Image.DecompressionBombError as exc:
                declared, limit = (re.findall(r"(\d+) pixels", str(exc)) + ["?", "?"])[:2]
                raise InputError(f"{f} declares {declared} pixels, over Pillow's limit of {limit} (a damaged "
                                 f"file or a decompression bomb); remove it or replace it with a smaller copy") from None
            except PIL.UnidentifiedImageError:
                skipped.append((f.name, "an empty file" if f.stat().st_size == 0 else "not an image"))
            except (OSError, SyntaxError, ValueError) as exc:  # PIL: truncated/corrupt files
                skipped.append((f.name, str(exc).split("\n")[0] or type(exc).__name__))
            bar.n = i + 1
            bar.refresh()
    return photos, skipped


def check_sizes(photos: list[Photo]) -> None:
    """A dataset holds one image size: InputError naming the odd photos otherwise."""
    sizes = {}
    for p in photos:
        sizes.setdefault(p.size, []).append(p.name)
    if len(sizes) == 1:
        return
    main = max(sizes, key=lambda s: len(sizes[s]))
    odd = [f"{n} ({s[0]}x{s[1]})" for s, names in sizes.items() if s != main for n in names]
    raise InputError(f"photos differ in size: {len(sizes[main])} are {main[0]}x{main[1]} but "
                     f"{', '.join(odd[:5])}{' ...' if len(odd) > 5 else ''} are not; remove those, or resize "
                     f"or crop them to {main[0]}x{main[1]}")


def stage_working_copy(photo: Photo, dst: Path) -> None:
    """Put ``photo`` at ``dst`` as COLMAP should see it: the same bytes (a hard link, else a copy) when no
    EXIF rotation applies, else the pixels turned upright (Pillow's exif_transpose) and re-encoded.

    ``dst`` may be a hard link to an input, left by an earlier run: it is unlinked, or replaced by a
    rename, and never written through, so the input is never touched."""
    dst.unlink(missing_ok=True)
    if photo.orientation == 1:
        try:
            dst.hardlink_to(photo.path)  # read only from here on: COLMAP never writes its inputs
            return
        except OSError:
            pass  # another filesystem, or no links allowed there: a copy
        with atomic_path(dst) as tmp:
            shutil.copyfile(photo.path, tmp)
        return
    with PIL.Image.open(photo.path) as im:
        up = PIL.ImageOps.exif_transpose(im).convert("RGB")
    jpeg = dst.suffix.lower() in (".jpg", ".jpeg")
    with atomic_path(dst) as tmp:  # the temporary name has no image suffix: say the format
        up.save(tmp, format="JPEG", quality=95) if jpeg else up.save(tmp, format="PNG")


def stage_inputs(photos: list[Photo], folder: Path) -> None:
    """Fill ``folder`` (SCENE/colmap/input, radiance's own) with the working copy of every photo, and
    nothing else: copies of photos no longer in the set are removed."""
    folder.mkdir(parents=True, exist_ok=True)
    names = {p.name for p in photos}
    for old in folder.iterdir():
        if old.name not in names and not old.is_dir():
            old.unlink()
    for p in photos:
        stage_working_copy(p, folder / p.name)
