"""What ``radiance poses`` shows while it works: a progress bar per stage on a terminal, one plain line
per stage elsewhere (a log file, CI), and notes, all on stderr."""

from __future__ import annotations

import sys
import time


def say(msg: str) -> None:
    """One line on stderr, at once."""
    print(msg, file=sys.stderr, flush=True)


class StageBar:
    """A tqdm bar of ``total`` images on a terminal; elsewhere one plain line when the stage ends.

    ``with StageBar(n, "reading") as bar:`` gives the tqdm bar; set ``bar.n`` and call ``bar.refresh()``
    (a disabled bar still counts, for the plain line)."""

    def __init__(self, total: int, label: str):
        from tqdm import tqdm

        self.label, self.t0, self.plain = label, time.perf_counter(), not sys.stderr.isatty()
        self.bar = tqdm(total=total, desc=f"{label:12s}", unit="img", dynamic_ncols=True, disable=self.plain)

    def __enter__(self):
        return self.bar

    def __exit__(self, *exc):
        if self.plain and exc[0] is None:
            say(f"{self.label}: {self.bar.n}/{self.bar.total} images, {time.perf_counter() - self.t0:.1f} s")
        self.bar.close()
        return False
