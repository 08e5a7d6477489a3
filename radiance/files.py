"""Writing files without losing any: atomic replacement, writable-folder checks, one-line disk errors, and a
lock that keeps two processes out of one output folder.

Every file radiance writes goes through ``atomic_path`` (or its two shorthands): the content is written to
a temporary name beside the target and renamed over it, so a kill, a full disk or an error leaves either
the old file or the new one, never half of one, and never a stray temporary file.
"""

from __future__ import annotations

import errno
import fcntl
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from radiance.errors import InputError

LOCK_NAME = ".radiance.lock"


def os_error(exc: OSError, path: Path | str) -> InputError:
    """The one-line InputError for an OSError met while writing ``path``: a full disk, a read-only or
    forbidden folder, or the system's own words for anything else (libraries that re-raise a full disk
    without its errno, such as OpenEXR, keep the system's words for it)."""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT) or os.strerror(errno.ENOSPC) in str(exc):
        return InputError(f"the disk is full: could not write {path}; free some space and run again")
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return InputError(f"cannot write {path} ({exc.strerror}); choose another --out or fix its permissions")
    return InputError(f"cannot write {path} ({exc.strerror or exc})")


@contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed over ``path`` when the block ends without an
    error, removed when it raises. An OSError (full disk, permissions) becomes a one-line InputError."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        raise os_error(exc, path) from None
    finally:
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp.unlink(missing_ok=True)


def write_text(path: Path | str, text: str) -> None:
    """Replace ``path`` by ``text`` atomically (see atomic_path)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_bytes(path: Path | str, data: bytes) -> None:
    """Replace ``path`` by ``data`` atomically (see atomic_path)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def check_writable(folder: Path | str, flag: str = "--out") -> None:
    """InputError (naming ``flag``) unless ``folder`` is, or can be created as, a folder this process can
    write into. Tried by creating and removing a probe file in the nearest existing folder: os.access
    answers yes to root even where writing fails (/sys, read-only mounts)."""
    folder = Path(folder)
    probe = folder
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(f"cannot write to {folder} ({probe} is not a folder); choose another {flag}")
    try:
        fd, name = tempfile.mkstemp(prefix=".radiance-probe-", dir=probe)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        raise InputError(f"cannot write to {folder} ({probe}: {exc.strerror or exc}); choose another {flag}") from None


@contextmanager
def folder_lock(folder: Path | str) -> Iterator[None]:
    """Hold an exclusive lock on ``folder`` (created if missing) for the block; InputError at once when
    another process holds it. The lock is the kernel's (flock), so a killed process never leaves it held."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fh = open(folder / LOCK_NAME, "a+")
    except OSError as exc:
        raise os_error(exc, folder / LOCK_NAME) from None
    with fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(f"{folder} is in use by another radiance process; wait for it to finish or choose "
                             "another --out") from None
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
