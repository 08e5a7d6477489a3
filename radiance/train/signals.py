"""Stop requests: while a fit runs, SIGINT (Ctrl-C) and SIGTERM are noted, not raised.

A KeyboardInterrupt raised wherever Python happens to be (inside a Dr.Jit kernel launch, or a custom op's
callback in the middle of a backward pass) leaves native code half done: a traceback at best, a
segmentation fault at worst. The handlers here only record the signal; the fit looks at the record between
steps, saves what it has done and raises radiance.errors.Interrupted itself.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from typing import Iterator

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """The first stop signal received while installed (``signum``; 0 while none)."""

    def __init__(self):
        self.signum = 0

    def note(self, signum: int, _frame) -> None:
        """Signal handler: remember the signal (the first one wins) and return at once."""
        self.signum = self.signum or signum


@contextmanager
def stop_requests() -> Iterator[StopRequest]:
    """Note SIGINT and SIGTERM in the StopRequest yielded, for the block; the previous handlers are back
    afterwards. Off the main thread (where Python cannot install handlers) the request never fires."""
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return
    previous = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    for s in STOP_SIGNALS:
        signal.signal(s, request.note)
    try:
        yield request
    finally:
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
