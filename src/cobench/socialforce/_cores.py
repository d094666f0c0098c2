"""How many cores the parallel kernels may use now: the allowed cores less what others keep busy.

numba's thread pool splits a launch into fixed blocks and waits for the slowest. When another
process keeps a core busy, the thread that lands there waits for the scheduler, and the launch
takes longer than one thread alone would (on a two-core machine, 2.4x a ``numpy.copy`` of the
points with one busy process against 1.0x single-threaded; 11x with two). So a launch uses
only as many threads as there are cores that other processes leave free.

The load is read from Linux's ``/proc/stat`` (every core's busy time since boot) and this
process's own CPU time, over the last ``window`` seconds: the busy time that is not ours is the
others'. Where it cannot be read for the cores this process may run on (no ``/proc/stat``, or
a container that shows the host's cores), every thread is used, as numba does by default.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

WINDOW = 0.1
"""Seconds of history behind an estimate: ``/proc/stat`` counts in 10 ms ticks, so over
0.1 s a core's load is known to a tenth."""

_STALE = 10
"""Windows after which a reading is too old to be the start of one: an estimate comes from
two readings at most this many windows apart."""


@dataclass(frozen=True, slots=True)
class _Reading:
    wall: float
    busy: float  # seconds of CPU time of every core, all processes
    own: float  # seconds of CPU time of this process, all threads


def _allowed_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class FreeCores:
    """Cores that other processes leave free, estimated over the last ``window`` seconds.

    Call it before a parallel launch: ``None`` until two readings are ``window`` apart (or
    where the load cannot be read), else a number between 0 and the allowed cores.
    """

    def __init__(
        self,
        window: float = WINDOW,
        *,
        stat_path: str = "/proc/stat",
        clock: Callable[[], float] = time.monotonic,
        own_time: Callable[[], float] = time.process_time,
    ) -> None:
        self.window = window
        self.stat_path = stat_path
        self.clock = clock
        self.own_time = own_time
        self.allowed = _allowed_cores()
        self._ticks = float(os.sysconf("SC_CLK_TCK")) if hasattr(os, "sysconf") else 100.0
        self._lock = threading.Lock()
        self._last: _Reading | None = None
        self._estimate: float | None = None
        self._readable = True

    def __call__(self) -> float | None:
        with self._lock:
            if not self._readable:
                return None
            now = self.clock()
            last = self._last
            if last is not None and now - last.wall < self.window:
                return self._estimate
            reading = self._read(now)
            if reading is None:
                self._readable = False
                return None
            if last is not None and reading.wall - last.wall <= _STALE * self.window:
                elapsed = reading.wall - last.wall
                others = ((reading.busy - last.busy) - (reading.own - last.own)) / elapsed
                self._estimate = min(max(self.allowed - others, 0.0), float(self.allowed))
            # else: the last reading is too old to say what the load is now; this one starts
            # the next window (the estimate stands until then)
            self._last = reading
            return self._estimate

    def _read(self, now: float) -> _Reading | None:
        """Every core's busy seconds from the aggregate ``cpu`` line (user, nice, system,
        irq, softirq, steal: not idle or iowait); None where that is not this process's
        cores."""
        try:
            with open(self.stat_path, encoding="ascii") as stat:
                lines = stat.read().splitlines()
        except OSError:
            return None
        cores = sum(1 for line in lines if line.startswith("cpu") and line[3:4].isdigit())
        if not lines or not lines[0].startswith("cpu ") or cores != self.allowed:
            return None
        try:
            fields = [float(value) for value in lines[0].split()[1:9]]
        except ValueError:
            return None
        if len(fields) < 8:
            return None
        user, nice, system, _idle, _iowait, irq, softirq, steal = fields
        busy = (user + nice + system + irq + softirq + steal) / self._ticks
        return _Reading(now, busy, self.own_time())


def threads_for(free: float | None, available: int) -> int:
    """Threads for a launch: the free cores rounded to the nearest whole (at least one, at
    most ``available``); all of them when the load is unknown."""
    if free is None:
        return available
    return max(1, min(available, math.floor(free + 0.5)))
