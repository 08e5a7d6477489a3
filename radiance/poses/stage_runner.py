"""Running one COLMAP stage from the user's process: start ``python -m radiance.poses.colmap_stages`` as a
child, copy its glog lines into SCENE/colmap/log.txt, turn them into a progress bar, and read its result.

A stage that fails on good input (COLMAP crashed or gave up) raises StageError naming the stage and the
log; one that failed because the disk filled up raises the one-line disk-full InputError instead.
"""

from __future__ import annotations

import errno
import json
import queue
import re
import shutil
import subprocess
import sys
import threading
from pathlib import Path

from radiance.errors import StageError
from radiance.files import os_error, write_text
from radiance.poses.progress import StageBar

PROGRESS = {  # glog line -> (done, total) for each stage's progress bar
    "features": re.compile(r"Processed file \[(\d+)/(\d+)\]"),
    "match": re.compile(r"Processing (?:image|block) \[(\d+)/(\d+)"),
    "map": re.compile(r"Registering image #\d+ \(num_reg_frames=(\d+)\)"),
    "bridge": re.compile(r"Processing block \[(\d+)/(\d+)"),
    "loops": re.compile(r"Processing block \[(\d+)/(\d+)"),
    "undistort": re.compile(r"Undistorting image \[(\d+)/(\d+)\]"),
}
LABELS = {"features": "features", "match": "matching", "map": "mapping", "bridge": "bridging",
          "loops": "loop closing", "undistort": "undistortion"}
GLOG_PREFIX = re.compile(r"^[IWEF]\d+ [\d:.]+ +\d+ \S+\] ")
# what COLMAP, SQLite and Python print when a write finds the disk full
DISK_FULL_SIGNS = ("No space left on device", "disk is full", "Disk quota exceeded", "out of disk space")
NEARLY_FULL_BYTES = 1 << 20  # a stage that failed with less free space than this ran out of it
STALL_SECONDS = 20.0  # a child silent this long on a full disk is stuck (COLMAP's undistorter waits forever)


def run_stage(stage: str, args: dict, work: Path, total: int) -> dict:
    """Run ``stage`` (a key of colmap_stages.STAGES) on ``args`` in a child; its result dict.

    work: SCENE/colmap (args, result and log.txt go there); total: images, for the progress bar.
    Raises StageError when the child fails, InputError when the disk is full.
    """
    args_path, result_path = work / f"{stage}.args.json", work / f"{stage}.result.json"
    write_text(args_path, json.dumps(args))
    result_path.unlink(missing_ok=True)
    log_path = work / "log.txt"
    cmd = [sys.executable, "-m", "radiance.poses.colmap_stages", stage, str(args_path), str(result_path)]
    with StageBar(total, LABELS[stage]) as bar:
        rc, tail, disk_full = _follow(cmd, log_path, stage, total, bar)
        if rc != 0 or not result_path.is_file():
            if disk_full or shutil.disk_usage(work).free < NEARLY_FULL_BYTES:
                raise os_error(OSError(errno.ENOSPC, "No space left on device"), work)
            last = GLOG_PREFIX.sub("", tail[-1]) if tail else ""
            why = f"exit code {rc}" if rc >= 0 else f"killed by signal {-rc}"
            cause = subprocess.CalledProcessError(rc, cmd, "\n".join(tail))
            raise StageError(f"COLMAP's {LABELS[stage]} stage failed ({why}: {last[:160]}); full log in "
                             f"{log_path}; --force starts every stage over") from cause
        result = json.loads(result_path.read_text())
        bar.n = (len(result["models"][0]["names"]) if result["models"] else bar.n) if stage == "map" else bar.total
        bar.refresh()
    return result


def _follow(cmd: list[str], log_path: Path, stage: str, total: int, bar) -> tuple[int, list[str], bool]:
    """Run ``cmd``, appending its output to ``log_path`` and showing progress on ``bar``.

    Returns (exit code, its last 5 lines, whether the disk filled up: a line said so, or the child fell
    silent for STALL_SECONDS with the disk full, and was stopped). A log that cannot be written (a full
    disk) stops the child and raises the one-line InputError."""
    try:
        log = open(log_path, "a", buffering=1)  # line-buffered: a full disk shows at the line, not at close
    except OSError as exc:
        raise os_error(exc, log_path) from None
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, errors="replace")
    except OSError as exc:
        log.close()
        raise StageError(f"cannot start COLMAP's {LABELS[stage]} stage ({exc.strerror or exc})") from exc
    tail: list[str] = []
    disk_full = False
    try:
        log.write(f"==== {stage}\n")
        for line in _lines(proc.stdout):
            if line is None:  # silent for STALL_SECONDS
                if shutil.disk_usage(log_path.parent).free < NEARLY_FULL_BYTES:
                    proc.kill()
                    return proc.wait(), tail, True
                continue
            log.write(line)
            tail = (tail + [line.rstrip()])[-5:]
            disk_full = disk_full or any(s in line for s in DISK_FULL_SIGNS)
            _show(stage, line, total, bar)
        return proc.wait(), tail, disk_full
    except OSError as exc:
        raise os_error(exc, log_path) from None
    finally:
        if proc.poll() is None:  # stopped early (an error, Ctrl-C): the child goes too
            proc.kill()
            proc.wait()
        proc.stdout.close()
        try:
            log.close()
        except OSError:
            pass  # line buffering leaves only the rest of a failed write to flush, and that is reported


def _lines(stream):
    """The lines of ``stream`` as they come, and None after every STALL_SECONDS without one (read by a
    thread, so the caller can look at the disk while the child is silent)."""
    lines: queue.Queue = queue.Queue()

    def read():
        try:
            for line in stream:
                lines.put(line)
        except (OSError, ValueError):  # the caller closed the stream (the child was stopped)
            pass
        lines.put("")

    threading.Thread(target=read, daemon=True).start()
    while True:
        try:
            line = lines.get(timeout=STALL_SECONDS)
        except queue.Empty:
            yield None
            continue
        if line == "":
            return
        yield line


def _show(stage: str, line: str, total: int, bar) -> None:
    """Move ``bar`` on a glog progress line; print the child's RADIANCE notes above it."""
    m = PROGRESS[stage].search(line)
    if m:
        if stage == "map":  # the mapper may restart (several models): show the most registered
            bar.n = max(bar.n, min(int(m.group(1)), total))
        elif stage == "match":
            bar.n = min(int(m.group(1)), bar.total)
        else:
            bar.total, bar.n = int(m.group(2)), int(m.group(1))
        bar.refresh()
    elif line.startswith("RADIANCE "):
        bar.write(line[len("RADIANCE "):].rstrip(), file=sys.stderr)
