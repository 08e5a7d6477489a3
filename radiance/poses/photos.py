"""Photos in: the files of a capture folder, each opened once (size after EXIF orientation), checked, and
copied upright into the working folder COLMAP reads. Inputs are never modified."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import PIL.Image
import PIL.ImageOps

from radiance.errors import InputError

IMAGE_EXTS = {".jpg", ".jpeg", ".png"}  # what Pillow and COLMAP both read; other files are ignored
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


def check_writable(scene) -> None:
    """InputError unless ``scene`` (created if missing) is a folder this process can write into."""
    s = Path(scene)
    try:
        s.mkdir(parents=True, exist_ok=True)
        probe = s / ".radiance_write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise InputError(f"cannot write to the output folder {s} ({exc.strerror}); "
                         f"pick another --out or fix its permissions") from None


def open_photo(path: Path) -> Photo:
    """Decode ``path`` fully (catching truncated files) and read its EXIF orientation; OSError if bad."""
    with PIL.Image.open(path) as im:
        orientation = int(im.getexif().get(0x0112, 1) or 1)
        im.load()
        w, h = im.size
    if orientation in (5, 6, 7, 8):  # 90-degree turns swap width and height
        w, h = h, w
    return Photo(path.name, path, (w, h), orientation)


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
    """Put ``photo`` at ``dst`` as COLMAP should see it: the same bytes when no EXIF rotation applies,
    else the pixels turned upright (Pillow's exif_transpose) and re-encoded. The input is never touched."""
    if photo.orientation == 1:
        if dst.exists():
            dst.unlink()
        try:
            dst.hardlink_to(photo.path)  # read-only use; COLMAP never writes its inputs
        except OSError:
            shutil.copyfile(photo.path, dst)
        return
    with PIL.Image.open(photo.path) as im:
        up = PIL.ImageOps.exif_transpose(im).convert("RGB")
    up.save(dst, quality=95) if dst.suffix.lower() in (".jpg", ".jpeg") else up.save(dst)
