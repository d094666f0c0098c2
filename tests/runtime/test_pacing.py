"""The pacer: stamps released with the wall clock at a speed, from the first stamp (or a reset),
never slower than asked and cut short by the stop event.

The schedule is checked on a fake clock (a loaded machine cannot make it flaky); only the stop
event's cutting a real wait short runs on the wall clock, with a one-sided bound.
"""

from __future__ import annotations

import threading
import time

import pytest

from cobench.runtime import pacing
from cobench.runtime.pacing import Pacer


class _FakeClock(threading.Event):
    """A monotonic clock that moves only when waited on (or told to), as the pacer's stop
    event that is never set: it records each wait."""

    def __init__(self) -> None:
        super().__init__()
        self.now = 1000.0
        self.waits: list[float] = []

    def monotonic(self) -> float:
        return self.now

    def wait(self, timeout: float | None = None) -> bool:
        assert timeout is not None, "the pacer never waits without a timeout"
        self.waits.append(timeout)
        self.now += timeout
        return False


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> _FakeClock:
    fake = _FakeClock()
    monkeypatch.setattr(pacing, "time", fake)
    return fake


def test_stamps_are_released_at_the_speed_from_the_first_one(clock: _FakeClock) -> None:
    pacer = Pacer(2.0, clock)
    pacer.wait_for(10.0)  # the origin: not waited for
    assert clock.waits == []
    pacer.wait_for(10.4)  # 0.2 s of wall clock at twice real time
    assert clock.waits == [pytest.approx(0.2)]
    pacer.wait_for(10.3)  # already due
    assert clock.waits == [pytest.approx(0.2)]


def test_a_loop_behind_schedule_gets_what_is_due_at_once_then_keeps_the_schedule(
    clock: _FakeClock,
) -> None:
    pacer = Pacer(1.0, clock)
    pacer.wait_for(0.0)
    clock.now += 0.5  # the loop's own work took half a second
    pacer.wait_for(0.3)  # due 0.2 s ago: not waited for
    assert clock.waits == []
    pacer.wait_for(1.0)  # the schedule is never moved: due 1 s after the origin
    assert clock.waits == [pytest.approx(0.5)]


def test_speed_zero_never_sleeps(clock: _FakeClock) -> None:
    pacer = Pacer(0.0, clock)
    pacer.wait_for(0.0)
    pacer.wait_for(1000.0)
    assert clock.waits == []


def test_a_reset_makes_the_next_stamp_the_origin(clock: _FakeClock) -> None:
    pacer = Pacer(1.0, clock)
    pacer.wait_for(50.0)
    pacer.reset()
    pacer.wait_for(0.0)  # a recording played again from its start
    assert clock.waits == []
    pacer.wait_for(0.1)
    assert clock.waits == [pytest.approx(0.1)]


def test_the_stop_event_cuts_a_wait_short() -> None:
    stop = threading.Event()
    pacer = Pacer(1.0, stop)
    pacer.wait_for(0.0)
    threading.Timer(0.1, stop.set).start()
    start = time.monotonic()
    pacer.wait_for(60.0)
    assert time.monotonic() - start < 30.0
