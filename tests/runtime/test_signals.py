"""stop_on_signals: a SIGTERM stops the command even when the kernel hands it to another
thread (Zenoh's, in a node), which once left a task tree manager asleep until SIGKILL."""

from __future__ import annotations

import signal
import threading
import time

from cobench.runtime.signals import stop_on_signals


def _signal_from_another_thread(sig: int) -> threading.Thread:
    """Soon, ``sig`` to a worker thread (not to the main thread, asleep in a wait by then)."""

    def send() -> None:
        time.sleep(0.3)
        signal.pthread_kill(threading.get_ident(), sig)

    worker = threading.Thread(target=send)
    worker.start()
    return worker


def test_a_sigterm_taken_by_another_thread_still_stops_the_wait() -> None:
    with stop_on_signals() as stop:
        worker = _signal_from_another_thread(signal.SIGTERM)
        assert stop.wait(10.0)  # a plain Event.wait would sleep the 10 s and say False
        worker.join()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handler put back


def test_the_stop_event_times_out_and_calls_also() -> None:
    called: list[bool] = []
    with stop_on_signals(also=lambda: called.append(True)) as stop:
        assert not stop.wait(0.25)
        worker = _signal_from_another_thread(signal.SIGINT)
        assert stop.wait()
        worker.join()
    assert called == [True]
