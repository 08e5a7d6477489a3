"""What ``radiance export`` may write over: nothing but its own earlier output.

Every file export writes carries MARKER near its start (a PLY or OBJ comment, the glTF asset's generator,
a JSON key, a COLMAP or XML comment), so a later export recognises its own files and replaces them, and
refuses, before any work, to touch a file or folder it did not write.
"""

from __future__ import annotations

from pathlib import Path

from radiance.errors import InputError
from radiance.files import check_writable

MARKER = "written by radiance export"
HEAD_BYTES = 1 << 16  # the marker sits in every format's header, well inside this


def written_by_export(path: Path) -> bool:
    """Whether the file ``path`` carries MARKER in its first HEAD_BYTES bytes."""
    try:
        with open(path, "rb") as fh:
            return MARKER.encode() in fh.read(HEAD_BYTES)
    except OSError:
        return False


def check_file_target(path: Path | str, suffixes: tuple[str, ...], flag: str) -> Path:
    """``path`` as a Path once it is fit to write: its extension one of ``suffixes``, and either absent or a
    file export wrote, in a writable folder; InputError (one line, naming ``flag``) otherwise."""
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        raise InputError(f"{flag} {path}: unknown extension {path.suffix or '(none)'!r}; use "
                         f"{', '.join(suffixes)}")
    if path.is_dir() or (path.exists() and not written_by_export(path)):
        raise InputError(f"{flag} {path} exists and was not written by radiance export; move it away or choose "
                         "another name")
    check_writable(path.parent, flag)
    return path


def check_folder_target(folder: Path | str, names: tuple[str, ...], flag: str) -> Path:
    """``folder`` as a Path once it is fit to write: absent, empty, or holding only ``names`` (files) whose
    first one export wrote; InputError (one line, naming ``flag``) otherwise."""
    folder = Path(folder)
    if folder.exists():
        if not folder.is_dir():
            raise InputError(f"{flag} {folder} is a file; give a folder to write into")
        found = list(folder.iterdir())
        strangers = [p.name for p in found if p.name not in names or not p.is_file()]
        ours = not found or written_by_export(folder / names[0])
        if strangers or not ours:
            shown = ", ".join(sorted(strangers)[:3]) or names[0]
            raise InputError(f"{flag} {folder} holds files radiance export did not write ({shown}); move them "
                             "away or choose another folder")
    check_writable(folder, flag)
    return folder
