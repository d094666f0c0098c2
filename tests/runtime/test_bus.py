"""Bus conformance: one suite, run against ``InProcessBus`` and against ``ZenohBus``.

For Zenoh the pair is two sessions on loopback, one listening and one connected to it; the
``server`` side publishes and serves, the ``client`` side subscribes and calls, so every
message crosses the TCP link. Deliveries are awaited with a deadline, never a fixed sleep.
"""

from __future__ import annotations

import itertools
import json
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import pytest

from cobench.runtime import (
    Bus,
    BusClosedError,
    InProcessBus,
    Reply,
    ServiceError,
    ServiceUnavailableError,
)
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

DEADLINE = 5.0
"""Seconds to wait for something that should happen at once."""

BAD_NAMES = ["no_slash", "/1abc", "/a//b", "", "/trailing/", "/has space", "/dash-ed"]

_topics = itertools.count()


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def wait_until(condition: Callable[[], bool], what: str, timeout: float = DEADLINE) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.002)


def unique(name: str) -> str:
    return f"/test/{name}_{next(_topics)}"


@dataclass
class Pair:
    """Two ends of one bus: ``server`` publishes and serves, ``client`` subscribes and calls."""

    server: Bus
    client: Bus
    remote: bool

    def sync(self) -> None:
        """Return once every declaration made so far is known to the other side.

        Zenoh propagates declarations asynchronously but in order over one link: once a
        subscriber declared *after* them is reachable from the other side, they are too.
        """
        if not self.remote:
            return
        self._sync(self.server, self.client)
        self._sync(self.client, self.server)

    @staticmethod
    def _sync(sender: Bus, receiver: Bus) -> None:
        topic = unique("sync")
        arrived = threading.Event()
        probe = receiver.subscribe(topic, lambda _: arrived.set())
        try:
            deadline = time.monotonic() + DEADLINE
            while not arrived.wait(0.005):
                if time.monotonic() > deadline:
                    raise AssertionError("the two Zenoh sessions did not see each other in 5 s")
                sender.publish(topic, b"probe")
        finally:
            probe.close()


@pytest.fixture(params=["inprocess", "zenoh"])
def pair(request: pytest.FixtureRequest) -> Iterator[Pair]:
    if request.param == "inprocess":
        bus = InProcessBus()
        try:
            yield Pair(bus, bus, remote=False)
        finally:
            bus.close()
        return
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    server = ZenohBus(ZenohOptions(listen=(endpoint,)))
    try:
        client = ZenohBus(ZenohOptions(connect=(endpoint,)))
        try:
            yield Pair(server, client, remote=True)
        finally:
            client.close()
    finally:
        server.close()


# -- topics -------------------------------------------------------------------------------


def test_reliable_publish_delivers_every_message_in_order(pair: Pair) -> None:
    topic = unique("ordered")
    received: list[bytes] = []
    pair.client.subscribe(topic, received.append)
    pair.sync()
    sent = [f"message {i}".encode() for i in range(200)]
    for payload in sent:
        pair.server.publish(topic, payload)
    wait_until(lambda: len(received) >= len(sent), "200 messages")
    assert received == sent


def test_payload_bytes_arrive_unchanged(pair: Pair) -> None:
    topic = unique("bytes")
    received: list[bytes] = []
    pair.client.subscribe(topic, received.append)
    pair.sync()
    sent = [bytes(range(256)), b"\x00", b"x" * (256 * 1024), '{"é": "✓"}'.encode()]
    for payload in sent:
        pair.server.publish(topic, payload)
    wait_until(lambda: len(received) >= len(sent), "4 messages")
    assert received == sent
    assert all(isinstance(payload, bytes) for payload in received)


def test_lossy_publish_delivers_at_low_rate(pair: Pair) -> None:
    topic = unique("lossy")
    received: list[bytes] = []
    pair.client.subscribe(topic, received.append)
    pair.sync()
    for i in range(5):
        pair.server.publish(topic, b"%d" % i, lossy=True)
    wait_until(lambda: len(received) >= 5, "5 lossy messages")
    assert received == [b"0", b"1", b"2", b"3", b"4"]


def test_topics_are_separate(pair: Pair) -> None:
    mine, other = unique("mine"), unique("other")
    received: list[bytes] = []
    sentinel: list[bytes] = []
    pair.client.subscribe(mine, received.append)
    pair.client.subscribe(other, sentinel.append)
    pair.sync()
    pair.server.publish(other, b"not for you")
    pair.server.publish(mine, b"for you")
    wait_until(lambda: sentinel and received, "both messages")
    assert received == [b"for you"]
    assert sentinel == [b"not for you"]


def test_a_raising_subscriber_does_not_stop_delivery_to_another(pair: Pair) -> None:
    topic = unique("raising")
    attempts: list[bytes] = []
    received: list[bytes] = []

    def broken(payload: bytes) -> None:
        attempts.append(payload)
        raise RuntimeError("subscriber bug")

    pair.client.subscribe(topic, broken)
    pair.client.subscribe(topic, received.append)
    pair.sync()
    sent = [b"%d" % i for i in range(10)]
    for payload in sent:
        pair.server.publish(topic, payload)
    wait_until(lambda: len(received) >= 10 and len(attempts) >= 10, "10 deliveries to each")
    assert received == sent
    assert attempts == sent  # the broken one keeps being called too


def test_closing_a_subscription_stops_its_delivery(pair: Pair) -> None:
    topic = unique("closing")
    closed: list[bytes] = []
    kept: list[bytes] = []
    subscription = pair.client.subscribe(topic, closed.append)
    pair.client.subscribe(topic, kept.append)
    pair.sync()
    pair.server.publish(topic, b"before")
    wait_until(lambda: closed and kept, "the first message")
    subscription.close()
    subscription.close()  # closing twice is harmless
    pair.server.publish(topic, b"after 1")
    pair.server.publish(topic, b"after 2")
    # The kept subscriber shares the session, so once it has both, the closed one would have too.
    wait_until(lambda: len(kept) >= 3, "the later messages")
    assert kept == [b"before", b"after 1", b"after 2"]
    assert closed == [b"before"]


# -- services -----------------------------------------------------------------------------


def test_call_returns_the_handlers_reply(pair: Pair) -> None:
    service = unique("echo")
    requests: list[bytes] = []

    def echo(request: bytes, reply: Reply) -> None:
        requests.append(request)
        reply(b"echo:" + request)

    pair.server.serve(service, echo)
    pair.sync()
    assert pair.client.call(service, b"\x00hello\xff", timeout=DEADLINE) == b"echo:\x00hello\xff"
    assert pair.client.call(service, b"second", timeout=DEADLINE) == b"echo:second"
    assert requests == [b"\x00hello\xff", b"second"]


def test_empty_request_and_reply(pair: Pair) -> None:
    service = unique("empty")
    requests: list[bytes] = []

    def handler(request: bytes, reply: Reply) -> None:
        requests.append(request)
        reply(b"")

    pair.server.serve(service, handler)
    pair.sync()
    assert pair.client.call(service, b"", timeout=DEADLINE) == b""
    assert requests == [b""]


def test_handler_may_reply_later_from_another_thread(pair: Pair) -> None:
    service = unique("deferred")
    handler_threads: list[int] = []
    reply_threads: list[int] = []
    workers: list[threading.Thread] = []

    def later(reply: Reply, request: bytes) -> None:
        time.sleep(0.05)
        reply_threads.append(threading.get_ident())
        reply(b"later:" + request)

    def handler(request: bytes, reply: Reply) -> None:
        handler_threads.append(threading.get_ident())
        worker = threading.Thread(target=later, args=(reply, request))
        workers.append(worker)
        worker.start()  # and return without answering

    pair.server.serve(service, handler)
    pair.sync()
    assert pair.client.call(service, b"x", timeout=DEADLINE) == b"later:x"
    for worker in workers:
        worker.join()
    assert reply_threads
    assert reply_threads[0] != handler_threads[0]


def test_a_request_can_be_answered_only_once(pair: Pair) -> None:
    service = unique("twice")
    errors: list[Exception] = []
    handled = threading.Event()

    def handler(request: bytes, reply: Reply) -> None:
        reply(b"first")
        try:
            reply(b"second")
        except RuntimeError as error:
            errors.append(error)
        handled.set()

    pair.server.serve(service, handler)
    pair.sync()
    assert pair.client.call(service, b"", timeout=DEADLINE) == b"first"
    # over Zenoh the reply can arrive before the server's thread tries the second one
    assert handled.wait(DEADLINE)
    assert len(errors) == 1
    assert "twice" in str(errors[0])


def test_call_without_a_server_raises_service_unavailable(pair: Pair) -> None:
    pair.sync()
    started = time.monotonic()
    with pytest.raises(ServiceUnavailableError, match="/test/nobody"):
        pair.client.call(unique("nobody"), b"anyone?", timeout=0.3)
    assert time.monotonic() - started < 3.0
    assert issubclass(ServiceUnavailableError, TimeoutError)


def test_a_handler_that_never_answers_times_out(pair: Pair, request: pytest.FixtureRequest) -> None:
    service = unique("silent")
    held: list[Reply] = []
    pair.server.serve(service, lambda request, reply: held.append(reply))
    pair.sync()
    started = time.monotonic()
    with pytest.raises(ServiceUnavailableError):
        pair.client.call(service, b"", timeout=0.3)
    assert time.monotonic() - started < 3.0
    assert len(held) == 1


def test_a_raising_handler_gives_service_error_and_keeps_serving(pair: Pair) -> None:
    service = unique("flaky")
    calls: list[bytes] = []

    def handler(request: bytes, reply: Reply) -> None:
        calls.append(request)
        if len(calls) == 1:
            raise RuntimeError("kaboom")
        reply(b"fine")

    pair.server.serve(service, handler)
    pair.sync()
    with pytest.raises(ServiceError, match="kaboom"):
        pair.client.call(service, b"1", timeout=DEADLINE)
    assert pair.client.call(service, b"2", timeout=DEADLINE) == b"fine"


def test_a_handler_that_raises_after_replying_still_delivers_the_reply(
    pair: Pair, request: pytest.FixtureRequest
) -> None:
    service = unique("late_crash")

    def handler(request: bytes, reply: Reply) -> None:
        reply(b"answer")
        raise RuntimeError("crash after replying")

    pair.server.serve(service, handler)
    pair.sync()
    assert pair.client.call(service, b"", timeout=DEADLINE) == b"answer"


def test_closing_a_service_stops_answering(pair: Pair) -> None:
    service = unique("closed_service")
    registration = pair.server.serve(service, lambda request, reply: reply(b"here"))
    pair.sync()
    assert pair.client.call(service, b"", timeout=DEADLINE) == b"here"
    registration.close()
    registration.close()

    def unavailable() -> bool:
        try:
            pair.client.call(service, b"", timeout=0.2)
        except ServiceUnavailableError:
            return True
        return False

    wait_until(unavailable, "the service to go away")


# -- names and lifecycle ------------------------------------------------------------------


def _operations(bus: Bus, name: str) -> dict[str, Callable[[], object]]:
    return {
        "publish": lambda: bus.publish(name, b""),
        "subscribe": lambda: bus.subscribe(name, lambda _: None),
        "serve": lambda: bus.serve(name, lambda request, reply: reply(b"")),
        "call": lambda: bus.call(name, b"", timeout=0.2),
    }


@pytest.mark.parametrize("operation", ["publish", "subscribe", "serve", "call"])
@pytest.mark.parametrize("name", BAD_NAMES)
def test_invalid_names_are_refused(pair: Pair, name: str, operation: str) -> None:
    for bus in {id(pair.server): pair.server, id(pair.client): pair.client}.values():
        with pytest.raises(ValueError, match="/task_tree/state"):
            _operations(bus, name)[operation]()


@pytest.mark.parametrize("operation", ["publish", "subscribe", "serve", "call"])
def test_a_closed_bus_raises_bus_closed(pair: Pair, operation: str) -> None:
    pair.client.close()
    pair.server.close()
    pair.server.close()  # closing twice is harmless
    for bus in (pair.server, pair.client):
        with pytest.raises(BusClosedError):
            _operations(bus, "/after/close")[operation]()


def test_closing_the_bus_ends_subscriptions(pair: Pair) -> None:
    topic = unique("ends")
    received: list[bytes] = []
    subscription = pair.client.subscribe(topic, received.append)
    pair.client.close()
    subscription.close()  # closing a subscription of a closed bus is harmless
    assert received == []


# -- in-process specifics -----------------------------------------------------------------


def test_in_process_bus_refuses_a_second_server_for_a_service() -> None:
    bus = InProcessBus()
    try:
        first = bus.serve("/svc", lambda request, reply: reply(b"first"))
        with pytest.raises(ValueError, match="already has a server"):
            bus.serve("/svc", lambda request, reply: reply(b"second"))
        assert bus.call("/svc", b"") == b"first"
        first.close()
        bus.serve("/svc", lambda request, reply: reply(b"second"))
        assert bus.call("/svc", b"") == b"second"
    finally:
        bus.close()


def test_in_process_bus_delivers_synchronously() -> None:
    bus = InProcessBus()
    try:
        received: list[bytes] = []
        bus.subscribe("/now", received.append)
        bus.publish("/now", b"1")
        assert received == [b"1"]  # before publish returns: single-process runs are deterministic
    finally:
        bus.close()


def test_in_process_bus_passes_requests_as_bytes() -> None:
    bus = InProcessBus()
    try:
        seen: list[object] = []

        def handler(request: bytes, reply: Reply) -> None:
            seen.append(request)
            reply(bytearray(b"ok"))

        bus.serve("/types", handler)
        answer = bus.call("/types", bytearray(b"req"))  # type: ignore[arg-type]
        assert answer == b"ok"
        assert type(answer) is bytes
        assert type(seen[0]) is bytes
    finally:
        bus.close()


def test_only_listening_sessions_leave_dialling_to_the_greater_id() -> None:
    """Two listening peers told of each other at once must not both dial: the crossing links
    can close each other for good (the restarted-planner flake of the launcher's kill -9
    test). A session that does not listen cannot be dialled, so it must dial everyone."""
    listening, _ = ZenohBus._config(ZenohOptions(listen=("tcp/127.0.0.1:0",)))
    dialling, _ = ZenohBus._config(ZenohOptions(connect=("tcp/127.0.0.1:7447",)))
    greater = {"peer": {"to_router": "always", "to_peer": "greater-zid"}}
    key = "scouting/gossip/autoconnect_strategy"
    assert json.loads(listening.get_json(key)) == greater
    assert json.loads(dialling.get_json(key)) is None  # Zenoh's default: dial every peer
