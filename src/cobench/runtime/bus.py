"""The bus: one small interface for topics and services, and its in-process implementation.

Payloads are bytes (``cobench.runtime.codec`` makes them); names are ROS-style
(``/task_tree/state``). A service handler receives the request and a ``reply`` function it may
call later, from any thread, exactly once: a node can queue requests and answer them in
batches (the task tree manager answers only after its change is on disk).

``InProcessBus`` delivers synchronously in the caller's thread, so a single-process run is
deterministic; ``cobench.runtime.zenoh_bus.ZenohBus`` implements the same interface across
processes.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Protocol

from cobench.runtime.names import check_name

log = logging.getLogger(__name__)

Reply = Callable[[bytes], None]
"""Sends the answer to one service request."""

ServiceHandler = Callable[[bytes, Reply], None]
"""Handles one request: ``handler(request, reply)``; calls ``reply(answer)`` once, now or later."""

DEFAULT_TIMEOUT = 5.0
"""Seconds a service call waits for its answer."""


class ServiceUnavailableError(TimeoutError):
    """No server answered the call in time (none is running, or it is stuck or gone)."""


class ServiceError(RuntimeError):
    """The server failed while handling the call (its handler raised)."""


class UnacceptedReplyError(ServiceUnavailableError):
    """Servers answered, but not one answer was acceptable (``call(accept=...)``): none came
    from the server the caller trusts. Nothing the caller does changes on such an answer."""


Accept = Callable[[bytes], str | None]
"""Judges one answer: None to take it, else why it is refused."""


class BusClosedError(RuntimeError):
    """The bus was used after ``close()``."""


class Subscription(Protocol):
    """A subscriber or service registration; ``close()`` stops it."""

    def close(self) -> None: ...


class Bus(Protocol):
    """Topics (publish/subscribe) and services (request/reply) between nodes."""

    def publish(self, topic: str, payload: bytes, *, lossy: bool = False) -> None:
        """Send ``payload`` to every subscriber of ``topic``.

        ``lossy=True`` marks a high-rate stream where dropping a stale sample beats waiting
        (hand positions); otherwise the publisher blocks rather than lose a message.
        """
        ...

    def subscribe(self, topic: str, callback: Callable[[bytes], None]) -> Subscription:
        """Call ``callback(payload)`` for each message on ``topic``."""
        ...

    def serve(self, service: str, handler: ServiceHandler) -> Subscription:
        """Answer calls to ``service`` with ``handler``."""
        ...

    def call(
        self,
        service: str,
        request: bytes,
        timeout: float = DEFAULT_TIMEOUT,
        *,
        accept: Accept | None = None,
    ) -> bytes:
        """Send ``request`` and return the answer; ``ServiceUnavailableError`` after ``timeout``.

        With ``accept``, every server that answers is heard, and the first answer ``accept``
        takes is returned; when all were refused, ``UnacceptedReplyError`` says why.
        """
        ...

    def close(self) -> None:
        """Release every subscription and connection."""
        ...


class _Registration:
    def __init__(self, remove: Callable[[], None]) -> None:
        self._remove: Callable[[], None] | None = remove

    def close(self) -> None:
        if self._remove is not None:
            self._remove()
            self._remove = None


class _Answer:
    """One pending call's reply slot: filled once, waited on by the caller."""

    def __init__(self) -> None:
        self._ready = threading.Event()
        self._payload: bytes | None = None
        self._lock = threading.Lock()

    def __call__(self, payload: bytes) -> None:
        with self._lock:
            if self._payload is not None:
                raise RuntimeError("a service request was answered twice")
            self._payload = bytes(payload)
        self._ready.set()

    def wait(self, timeout: float) -> bytes | None:
        self._ready.wait(timeout)
        return self._payload


class InProcessBus:
    """All nodes in one process: delivery is a direct, synchronous call.

    A subscriber that raises is logged and does not stop delivery to the others.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subscribers: dict[str, list[Callable[[bytes], None]]] = {}
        self._services: dict[str, ServiceHandler] = {}
        self._closed = False

    def publish(self, topic: str, payload: bytes, *, lossy: bool = False) -> None:
        check_name(topic)
        with self._lock:
            self._check_open()
            callbacks = list(self._subscribers.get(topic, ()))
        for callback in callbacks:
            try:
                callback(payload)
            except Exception:
                log.exception("subscriber of %s raised", topic)

    def subscribe(self, topic: str, callback: Callable[[bytes], None]) -> Subscription:
        check_name(topic)
        with self._lock:
            self._check_open()
            self._subscribers.setdefault(topic, []).append(callback)

        def remove() -> None:
            with self._lock:
                callbacks = self._subscribers.get(topic, [])
                if callback in callbacks:
                    callbacks.remove(callback)

        return _Registration(remove)

    def serve(self, service: str, handler: ServiceHandler) -> Subscription:
        check_name(service)
        with self._lock:
            self._check_open()
            if service in self._services:
                raise ValueError(f"service {service} already has a server on this bus")
            self._services[service] = handler

        def remove() -> None:
            with self._lock:
                if self._services.get(service) is handler:
                    del self._services[service]

        return _Registration(remove)

    def call(
        self,
        service: str,
        request: bytes,
        timeout: float = DEFAULT_TIMEOUT,
        *,
        accept: Accept | None = None,
    ) -> bytes:
        check_name(service)
        with self._lock:
            self._check_open()
            handler = self._services.get(service)
        if handler is None:
            raise ServiceUnavailableError(f"no server for service {service}")
        answer = _Answer()
        try:
            handler(bytes(request), answer)
        except Exception as error:
            log.exception("server of %s raised", service)
            if answer.wait(0.0) is None:  # an answer already sent stands, as over Zenoh
                raise ServiceError(f"server of {service} failed: {error}") from error
        payload = answer.wait(timeout)
        if payload is None:
            raise ServiceUnavailableError(f"service {service} did not answer within {timeout} s")
        refused = None if accept is None else accept(payload)
        if refused is not None:
            raise UnacceptedReplyError(f"the answer of {service} was refused: {refused}")
        return payload

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._subscribers.clear()
            self._services.clear()

    def _check_open(self) -> None:
        if self._closed:
            raise BusClosedError("the bus is closed")
