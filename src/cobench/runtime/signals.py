"""Stopping a long-running command on SIGINT or SIGTERM, the same way everywhere.

``with stop_on_signals() as stop: ... stop.wait()`` installs handlers that set ``stop`` (and
call ``also``, if given), and puts the previous handlers back on leaving. Signals reach the
main thread only, so elsewhere (a test calling a command's ``main`` from a worker thread)
nothing is installed and the event is still returned.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def stop_on_signals(also: Callable[[], object] | None = None) -> Iterator[threading.Event]:
    """An event set by SIGINT or SIGTERM while the block runs (see the module doc)."""
    stop = threading.Event()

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
