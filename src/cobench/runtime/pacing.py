"""Pacing a loop against the wall clock: iterations stamped in their own time (a recording's
stamps, a simulation's seconds) play out at ``speed`` times real time.

One pacer for the project: the hand tracker node plays an MCAP recording or the simulated
Kinect with it, the real-time episode of the demo (``cobench.scenarios.realtime``) and the
training service's skill playback pace the simulation with it.
"""

from __future__ import annotations

import threading
import time


class Pacer:
    """Sleeps so that stamps advance with the wall clock at ``speed`` times real time.

    The first stamp after construction (or :meth:`reset`) is the origin: it is not waited for,
    and every later stamp ``t`` is released ``(t - t0) / speed`` wall seconds after it. The
    schedule is never moved: a loop that falls behind gets every stamp already due at once,
    until it is back on time (so is a stamp earlier than the origin).

    Args:
        speed: times real time (1: real time, 2: twice as fast); 0 or less never sleeps (as
            fast as possible).
        stop: set to cut a wait short (the loop checks it after :meth:`wait_for` returns).
    """

    def __init__(self, speed: float, stop: threading.Event) -> None:
        self.speed = speed
        self.stop = stop
        self._origin: tuple[float, float] | None = None

    def reset(self) -> None:
        """Forget the origin: the next stamp starts the clock again (a recording played
        again from its start)."""
        self._origin = None

    def wait_for(self, t: float) -> None:
        """Return once the wall clock has reached stamp ``t`` (or ``stop`` is set)."""
        if self.speed <= 0:
            return
        if self._origin is None:
            self._origin = (t, time.monotonic())
            return
        t0, wall0 = self._origin
        delay = wall0 + (t - t0) / self.speed - time.monotonic()
        if delay > 0:
            self.stop.wait(delay)
