"""Time on the bus: simulated time on ``/clock`` (the ROS convention), monotonic otherwise.

In simulation the simulator is the clock: it publishes ``/clock`` (``rosgraph_msgs/msg/Clock``:
``{"clock": {"sec", "nanosec"}}``) at every control tick, before the tick's data, and the
nodes that keep time (the social force window, the executive's decision rate) take "now" from
it. On hardware there is no ``/clock`` and nodes use ``time.monotonic()``.

Stamps carry whole nanoseconds, so a time that crosses the bus as a stamp comes back as
``stamp_seconds(t)``, not always as ``t`` to the last bit. A simulation that must give the
same episode in one process and across many (``cobench run --distributed``) therefore keeps
its own time in stamp resolution: ``stamp_seconds`` is idempotent, so every node sees the
very float the simulator used.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import msgspec

from cobench.runtime.bus import Bus, Subscription
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.nodes.messages import Time

CLOCK_TOPIC = "/clock"
"""Where simulated time is published."""


class ClockMessage(msgspec.Struct, frozen=True):
    """``rosgraph_msgs/msg/Clock``."""

    clock: Time


def stamp_seconds(t: float) -> float:
    """``t`` rounded to the nanosecond, as a stamp carries it (idempotent)."""
    return Time.from_seconds(t).seconds()


def clock_message(t: float) -> bytes:
    """The ``/clock`` payload for simulated time ``t`` (s)."""
    return encode(ClockMessage(Time.from_seconds(t)))


def decode_clock(payload: bytes) -> float:
    """The time (s) of a ``/clock`` payload; ``MessageError`` if it is not one."""
    return decode(payload, ClockMessage, max_bytes=4096).clock.seconds()


class SimClock:
    """Follows ``/clock`` on a bus: ``now()`` is the latest simulated time (``None`` before
    the first message); ``on_tick`` (if given) is called with each new time, on the bus's
    thread. Times that go backwards by more than ``restart_after`` s mean a new simulation and
    are taken; smaller steps back are dropped as out of order."""

    def __init__(
        self,
        bus: Bus,
        on_tick: Callable[[float], object] | None = None,
        *,
        restart_after: float = 1.0,
    ) -> None:
        self._lock = threading.Lock()
        self._now: float | None = None
        self._on_tick = on_tick
        self._restart_after = restart_after
        self.dropped = 0
        """Messages dropped as malformed or out of order."""
        self._subscription: Subscription = bus.subscribe(CLOCK_TOPIC, self._on_payload)

    def now(self) -> float | None:
        """The latest simulated time, or None before any."""
        with self._lock:
            return self._now

    def close(self) -> None:
        """Stop following the clock."""
        self._subscription.close()

    def _on_payload(self, payload: bytes) -> None:
        try:
            t = decode_clock(payload)
        except MessageError:
            self.dropped += 1
            return
        with self._lock:
            last = self._now
            if last is not None and t < last and last - t < self._restart_after:
                self.dropped += 1
                return
            self._now = t
        if self._on_tick is not None:
            self._on_tick(t)


def monotonic() -> float:
    """Hardware time: seconds of ``time.monotonic()``."""
    return time.monotonic()
