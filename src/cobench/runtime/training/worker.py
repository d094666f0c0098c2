"""The training bench's worker: one thread doing the bench's work in the order it was asked.

The bus may call handlers on a shared thread (Zenoh's callback thread; the in-process bus
calls them on the caller's), so work on the bench goes through a queue to this thread, which
replies. A play therefore never blocks the bus: bench requests that arrive while a play is
queued or running are refused as busy rather than left waiting, and a stop aborts the play.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from cobench.runtime.bus import Reply, ServiceHandler
from cobench.runtime.training.messages import (
    RequestError,
    Work,
    answer,
    refusal,
    request_or_refuse,
)
from cobench.runtime.training.names import STOP

log = logging.getLogger(__name__)

__all__ = ["BenchWorker"]


@dataclass(frozen=True, slots=True)
class _Job:
    service: str
    work: Work
    request: dict[str, Any]
    reply: Reply
    play: bool


_CLOSE = object()


class BenchWorker:
    """The thread the training bench's work runs on, and the handlers that queue it.

    Args:
        playing: the name of the skill playing now, if any (for the busy refusal).
    """

    def __init__(self, playing: Callable[[], str | None]) -> None:
        self._playing = playing
        self._lock = threading.Lock()
        self._plays = 0  # plays queued or running (guarded by _lock)
        self._closed = False
        self._abort = threading.Event()
        self._queue: queue.SimpleQueue[_Job | object] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._work, name="training", daemon=True)
        self._thread.start()

    @property
    def abort(self) -> threading.Event:
        """Set while the play under way should stop (``/skills/stop``, or closing); cleared
        when a play is queued with none queued or running before it."""
        return self._abort

    def handler(self, service: str, work: Work, play: bool = False) -> ServiceHandler:
        """A handler passing the request to the worker, which replies; ``play``: the work
        plays a skill (later bench requests are refused until it ends)."""

        def handle(payload: bytes, reply: Reply) -> None:
            request = request_or_refuse(service, payload, reply)
            if request is None:
                return
            with self._lock:
                busy = self._busy_refusal()
                if busy is None:
                    if play:
                        if self._plays == 0:
                            self._abort.clear()
                        self._plays += 1
                    self._queue.put(_Job(service, work, request, reply, play))
            if busy is not None:
                reply(refusal(service, RequestError(busy)))

        return handle

    def stop_play(self) -> bool:
        """Abort the play queued or under way; whether there was one."""
        with self._lock:
            running = self._plays > 0
        if running:
            self._abort.set()
        return running

    def close(self) -> bool:
        """Refuse new work, abort a play under way, finish what is queued and stop the
        thread; ``False`` if it was closed already."""
        with self._lock:
            if self._closed:
                return False
            self._closed = True
            self._queue.put(_CLOSE)
        self._abort.set()
        if self._thread.is_alive():
            self._thread.join()
        return True

    def _busy_refusal(self) -> str | None:
        if self._closed:
            return "the training service is closed"
        if self._plays:
            return (
                f"the training bench is busy playing {self._playing() or 'a skill'!r}; wait for "
                f"it to finish or call {STOP}"
            )
        return None

    def _work(self) -> None:
        while True:
            job = self._queue.get()
            if not isinstance(job, _Job):
                return
            try:
                job.reply(answer(job.service, job.work, job.request))
            except Exception:
                log.exception("could not reply to %s", job.service)
            finally:
                if job.play:
                    with self._lock:
                        self._plays -= 1
