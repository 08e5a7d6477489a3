"""Stop requests: SIGINT / SIGTERM are noted (not raised) while installed, and the old handlers return."""

from __future__ import annotations

import os
import signal
import threading

from radiance.train.signals import stop_requests


def test_signals_are_noted_and_the_previous_handlers_come_back():
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with stop_requests() as stop:
        assert stop.signum == 0
        os.kill(os.getpid(), signal.SIGTERM)  # would end the process under the default handler
        os.kill(os.getpid(), signal.SIGINT)  # would raise KeyboardInterrupt
        assert stop.signum == signal.SIGTERM  # the first one wins
    assert {s: signal.getsignal(s) for s in before} == before


def test_off_the_main_thread_nothing_is_installed():
    seen = []

    def worker():
        with stop_requests() as stop:
            seen.append((stop.signum, signal.getsignal(signal.SIGINT)))

    before = signal.getsignal(signal.SIGINT)
    thread = threading.Thread(target=worker)
    thread.start()
    thread.join()
    assert seen == [(0, before)]
