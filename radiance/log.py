"""Messages of the ``radiance`` commands: each module logs to ``logging.getLogger(__name__)``; ``configure``
(called once by the command, and by a child process it starts) prints INFO and above as plain lines on
stderr, through tqdm so that a progress bar on the terminal is redrawn below them."""

from __future__ import annotations

import logging
import sys

ROOT = "radiance"


class _StderrLines(logging.Handler):
    """Writes each record as one plain line to the current sys.stderr (looked up per record: a test's
    captured stream, or the terminal)."""

    def emit(self, record: logging.LogRecord) -> None:
        from tqdm import tqdm

        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:  # noqa: BLE001  (logging's own rule: a failing handler never breaks the program)
            self.handleError(record)


def configure(debug: bool = False) -> None:
    """Log the ``radiance`` loggers' INFO (DEBUG with ``debug``) to stderr; calling it again only sets the level."""
    logger = logging.getLogger(ROOT)
    if not any(isinstance(h, _StderrLines) for h in logger.handlers):
        handler = _StderrLines()
        handler.setFormatter(logging.Formatter("%(message)s"))
        logger.addHandler(handler)
    logger.setLevel(logging.DEBUG if debug else logging.INFO)
