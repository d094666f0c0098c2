"""The pacer: stamps released with the wall clock at a speed, from the first stamp (or a reset),
never slower than asked and cut short by the stop event."""

from __future__ import annotations

import threading
import time

from cobench.runtime.pacing import Pacer


def _waited(pacer: Pacer, t: float) -> float:
    start = time.monotonic()
    pacer.wait_for(t)
    return time.monotonic() - start


def test_stamps_are_released_at_the_speed_from_the_first_one() -> None:
    pacer = Pacer(2.0, threading.Event())
    assert _waited(pacer, 10.0) < 0.05  # the origin: not waited for
    start = time.monotonic()
    pacer.wait_for(10.4)  # 0.2 s of wall clock at twice real time
    pacer.wait_for(10.3)  # already due
    assert 0.18 <= time.monotonic() - start < 0.5


def test_speed_zero_never_sleeps() -> None:
    pacer = Pacer(0.0, threading.Event())
    pacer.wait_for(0.0)
    assert _waited(pacer, 1000.0) < 0.05


def test_a_reset_makes_the_next_stamp_the_origin() -> None:
    pacer = Pacer(1.0, threading.Event())
    pacer.wait_for(50.0)
    pacer.reset()
    assert _waited(pacer, 0.0) < 0.05  # a recording played again from its start
    assert 0.08 <= _waited(pacer, 0.1) < 0.4


def test_the_stop_event_cuts_a_wait_short() -> None:
    stop = threading.Event()
    pacer = Pacer(1.0, stop)
    pacer.wait_for(0.0)
    threading.Timer(0.1, stop.set).start()
    assert _waited(pacer, 60.0) < 5.0
