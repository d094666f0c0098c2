"""Stopping a long-running command on SIGINT or SIGTERM, the same way everywhere.

``with stop_on_signals() as stop: ... stop.wait()`` installs handlers that set ``stop`` (and
call ``also``, if given), and puts the previous handlers back on leaving. Handlers run in the
main thread only, so elsewhere (a test calling a command's ``main`` from a worker thread)
nothing is installed and the event is still returned.

The kernel may deliver the signal to any thread of the process: to one of Zenoh's, say.
Python then only notes it, and runs the handler the next time the main thread runs bytecode;
a main thread asleep in ``Event.wait()`` would sleep through the ``SIGTERM`` until the
launcher's ``SIGKILL``. So the event's ``wait`` wakes every :data:`POLL` seconds to let the
handler run.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM)

POLL = 0.1
"""Seconds between the wake-ups of a wait on the stop event (see the module doc)."""


class StopEvent(threading.Event):
    """A ``threading.Event`` whose ``wait`` lets a pending signal handler run within
    :data:`POLL` seconds (see the module doc)."""

    def wait(self, timeout: float | None = None) -> bool:
        """Like ``Event.wait``: True once set, False when ``timeout`` passed first."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = POLL if deadline is None else min(POLL, deadline - time.monotonic())
            if left <= 0:
                return self.is_set()
            if super().wait(left):
                return True


@contextmanager
def stop_on_signals(also: Callable[[], object] | None = None) -> Iterator[threading.Event]:
    """An event set by SIGINT or SIGTERM while the block runs (see the module doc)."""
    stop = StopEvent()

    def handler(signum: int, frame: object) -> None:
        stop.set()
        if also is not None:
            also()

    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in SIGNALS:
            previous[sig] = signal.signal(sig, handler)
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
