"""The rosbridge gateway over a real WebSocket server: roslibpy as the client, the task tree
manager behind it, protocol errors over a raw WebSocket, and backpressure (a stalled client
never slows the bus publisher; reliable topics disconnect it instead of dropping).
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import roslibpy
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import ClientConnection, connect

from cobench.runtime import InProcessBus
from cobench.runtime.codec import encode
from cobench.runtime.nodes.messages import HAND_TOPIC, HandPosition, Header, Point, Time
from cobench.runtime.rosbridge.gateway import (
    DEFAULT_TOPICS,
    ClientStats,
    RosbridgeGateway,
    RosbridgeServer,
    serve_rosbridge,
)
from cobench.runtime.rosbridge.messages import STRING, TopicSpec
from cobench.runtime.rosbridge.session import ClientSession, Frame
from cobench.runtime.tasktree import EVENTS, STATE, TaskStore, TaskTreeManager
from cobench.tasks import load_task_definition, snapshot_node

DEADLINE = 5.0
HAND_COMMAND = "/hand/command"


# -- helpers ------------------------------------------------------------------------------


def wait_for(condition: Callable[[], bool], what: str, timeout: float = DEADLINE) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


class Inbox:
    """Messages received by a callback on another thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._items: list[Any] = []

    def __call__(self, item: Any) -> None:
        with self._lock:
            self._items.append(item)

    @property
    def items(self) -> list[Any]:
        with self._lock:
            return list(self._items)

    def wait(self, condition: Callable[[list[Any]], bool], what: str) -> list[Any]:
        wait_for(lambda: condition(self.items), what)
        return self.items


def bus_inbox(bus: InProcessBus, topic: str) -> Inbox:
    inbox = Inbox()
    bus.subscribe(topic, lambda payload: inbox(json.loads(payload)))
    return inbox


def data_of(messages: list[Any]) -> list[Any]:
    """The JSON inside each ``std_msgs/String``."""
    return [json.loads(message["data"]) for message in messages]


def stats_of(gateway: RosbridgeGateway, client: int) -> ClientStats:
    return next(s for s in gateway.client_stats() if s.client == client)


def newest_client(gateway: RosbridgeGateway) -> int:
    return max(s.client for s in gateway.client_stats())


def subscribed(gateway: RosbridgeGateway, topic: str, clients: int = 1) -> Callable[[], bool]:
    return lambda: (
        sum(topic in s.subscriptions for s in gateway.client_stats() if s.open) >= clients
    )


def hand(x: float, y: float, z: float, t: float = 12.5) -> HandPosition:
    header = Header(stamp=Time.from_seconds(t), frame_id="world")
    return HandPosition(header=header, point=Point(x, y, z), confidence=0.9, stale=False)


POINT_STAMPED = {
    "header": {"stamp": {"sec": 3, "nanosec": 500}, "frame_id": "world"},
    "point": {"x": 0.1, "y": -0.2, "z": 0.05},
}


# -- a raw client, for protocol errors ----------------------------------------------------


class Raw:
    """A plain WebSocket client speaking rosbridge JSON."""

    def __init__(self, url: str) -> None:
        self._stack = ExitStack()
        self.ws: ClientConnection = self._stack.enter_context(
            connect(url, open_timeout=DEADLINE, close_timeout=1)
        )

    def send(self, message: dict[str, Any] | str | bytes) -> None:
        self.ws.send(message if isinstance(message, str | bytes) else json.dumps(message))

    def recv(self, timeout: float = DEADLINE) -> dict[str, Any]:
        text = self.ws.recv(timeout=timeout)
        reply: dict[str, Any] = json.loads(text)
        return reply

    def recv_op(self, op: str) -> dict[str, Any]:
        while True:
            reply = self.recv()
            if reply["op"] == op:
                return reply

    def close(self) -> None:
        self._stack.close()


class Stalled:
    """A WebSocket client that subscribes, then never reads (a frozen browser tab).

    It speaks just enough WebSocket by hand (no library thread reads for it), and keeps its
    receive buffer small, so the server's backlog for it builds up at once.
    """

    def __init__(self, port: int, subscribe: list[str], *, queue_length: int = 0) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        self.sock.settimeout(DEADLINE)
        self.sock.connect(("127.0.0.1", port))
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                "Sec-WebSocket-Version: 13\r\n\r\n"
            ).encode()
        )
        response = b""
        while b"\r\n\r\n" not in response:
            response += self.sock.recv(1)
        assert response.startswith(b"HTTP/1.1 101"), response
        for topic in subscribe:
            self.send({"op": "subscribe", "topic": topic, "queue_length": queue_length})

    def send(self, message: dict[str, Any]) -> None:
        payload = json.dumps(message).encode()
        mask = os.urandom(4)
        assert len(payload) < 65536
        header = struct.pack("!BBH", 0x81, 0x80 | 126, len(payload)) + mask
        self.sock.sendall(header + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def _read(self, n: int) -> bytes:
        data = b""
        while len(data) < n:
            chunk = self.sock.recv(n - len(data))
            if not chunk:
                raise ConnectionError("closed by the server")
            data += chunk
        return data

    def frame(self) -> tuple[int, bytes]:
        """(opcode, payload) of the next frame from the server."""
        first, second = self._read(2)
        length = second & 0x7F
        if length == 126:
            (length,) = struct.unpack("!H", self._read(2))
        elif length == 127:
            (length,) = struct.unpack("!Q", self._read(8))
        return first & 0x0F, self._read(length)

    def read_until_closed(self) -> int | None:
        """Read everything; the close code the server sent, or None if it cut the connection."""
        try:
            while True:
                opcode, payload = self.frame()
                if opcode == 0x8:
                    return int(struct.unpack("!H", payload[:2])[0]) if payload else None
        except (ConnectionError, OSError):
            return None

    def close(self) -> None:
        self.sock.close()


# -- fixtures -----------------------------------------------------------------------------


@pytest.fixture
def bus() -> Iterator[InProcessBus]:
    bus = InProcessBus()
    try:
        yield bus
    finally:
        bus.close()


@pytest.fixture
def gateway(bus: InProcessBus) -> Iterator[RosbridgeGateway]:
    with RosbridgeGateway(bus, queue_size=64, service_timeout=DEADLINE) as gateway:
        yield gateway


@pytest.fixture
def manager(
    bus: InProcessBus, gateway: RosbridgeGateway, tmp_path: Path
) -> Iterator[TaskTreeManager]:
    store = TaskStore(tmp_path / "construction.taskdb")
    try:
        with TaskTreeManager(load_task_definition("construction"), store, bus) as manager:
            yield manager
    finally:
        store.close()


@pytest.fixture
def server(gateway: RosbridgeGateway) -> Iterator[RosbridgeServer]:
    with RosbridgeServer(gateway, port=0, close_timeout=0.2, socket_send_buffer=16384) as server:
        yield server


@pytest.fixture
def ros(server: RosbridgeServer) -> Iterator[roslibpy.Ros]:
    client = roslibpy.Ros(host="127.0.0.1", port=server.port)
    client.run(timeout=DEADLINE)
    try:
        yield client
    finally:
        client.close()


@pytest.fixture
def raw(server: RosbridgeServer) -> Iterator[Raw]:
    client = Raw(server.url)
    try:
        yield client
    finally:
        client.close()


# -- the task tree over roslibpy -----------------------------------------------------------


def test_a_claim_over_rosbridge_is_answered_and_its_change_published(
    manager: TaskTreeManager, gateway: RosbridgeGateway, ros: roslibpy.Ros
) -> None:
    events, states = Inbox(), Inbox()
    roslibpy.Topic(ros, EVENTS, "std_msgs/String").subscribe(events)
    roslibpy.Topic(ros, STATE, "std_msgs/msg/String").subscribe(states)
    # The state topic is latched: the snapshot of the start arrives on subscribing.
    first = data_of(states.wait(lambda m: len(m) >= 1, "the latched snapshot"))[0]
    assert first["version"] == 0
    assert snapshot_node(first, "place_top")["owner"] is None

    adjust = roslibpy.Service(ros, "/task_tree/adjust", "cobench/AdjustTaskTree")
    reply = adjust.call(
        roslibpy.ServiceRequest({"op": "claim", "node": "place_top", "agent": "human"}),
        timeout=DEADLINE,
    )
    assert reply["ok"] is True
    assert reply["version"] == 1

    (event,) = data_of(events.wait(lambda m: len(m) >= 1, "the claim event"))
    assert (event["op"], event["node"], event["agent"], event["version"]) == (
        "claim",
        "place_top",
        "human",
        1,
    )
    assert {"node": "place_top", "status": "claimed", "owner": "human"} in event["changes"]
    latest = data_of(states.wait(lambda m: len(m) >= 2, "the snapshot after the claim"))[-1]
    assert latest["version"] == 1
    assert snapshot_node(latest, "place_top")["owner"] == "human"
    assert snapshot_node(latest, "pickup_red")["owner"] == "human"
    assert manager.version == 1


def test_a_refused_request_is_answered_with_the_managers_error(
    manager: TaskTreeManager, ros: roslibpy.Ros
) -> None:
    adjust = roslibpy.Service(ros, "/task_tree/adjust", "cobench/AdjustTaskTree")
    claim = {"op": "claim", "node": "join_bases", "agent": "robot"}
    assert adjust.call(roslibpy.ServiceRequest(claim), timeout=DEADLINE)["ok"] is True

    taken = {"op": "claim", "node": "join_bases", "agent": "human"}
    reply = adjust.call(roslibpy.ServiceRequest(taken), timeout=DEADLINE)
    assert reply["ok"] is False
    assert reply["code"] == "already_claimed"
    assert "robot" in reply["error"]
    assert reply["version"] == 1

    bogus = {"op": "grab", "node": "join_bases", "agent": "human"}
    reply = adjust.call(roslibpy.ServiceRequest(bogus), timeout=DEADLINE)
    assert (reply["ok"], reply["code"]) == (False, "invalid_request")
    assert manager.version == 1


def test_a_call_to_a_service_that_is_not_bridged_fails_at_once(ros: roslibpy.Ros) -> None:
    with pytest.raises(roslibpy.core.ServiceException, match="unknown service"):
        roslibpy.Service(ros, "/robot/shutdown", "std_srvs/Trigger").call(
            roslibpy.ServiceRequest({}), timeout=DEADLINE
        )


def test_a_service_without_a_server_fails_instead_of_hanging(
    bus: InProcessBus, ros: roslibpy.Ros
) -> None:
    # The gateway bridges /task_tree/adjust, but no manager runs on this bus.
    with pytest.raises(roslibpy.core.ServiceException, match="no server"):
        roslibpy.Service(ros, "/task_tree/adjust", "cobench/AdjustTaskTree").call(
            roslibpy.ServiceRequest({"op": "claim", "node": "build", "agent": "human"}),
            timeout=DEADLINE,
        )


# -- the hand --------------------------------------------------------------------------------


def test_the_hand_on_the_bus_arrives_as_a_point_stamped(
    bus: InProcessBus, gateway: RosbridgeGateway, ros: roslibpy.Ros
) -> None:
    received = Inbox()
    roslibpy.Topic(ros, HAND_TOPIC, "geometry_msgs/PointStamped").subscribe(received)
    wait_for(subscribed(gateway, HAND_TOPIC), "the hand subscription")
    bus.publish(HAND_TOPIC, encode(hand(0.25, -0.1, 0.04)), lossy=True)
    (msg,) = received.wait(lambda m: len(m) >= 1, "the hand")
    assert msg == {
        "header": {"stamp": {"sec": 12, "nanosec": 500_000_000}, "frame_id": "world"},
        "point": {"x": 0.25, "y": -0.1, "z": 0.04},
    }


def test_a_client_publish_to_the_hand_command_reaches_the_bus(
    bus: InProcessBus, ros: roslibpy.Ros
) -> None:
    commands = bus_inbox(bus, HAND_COMMAND)
    topic = roslibpy.Topic(ros, HAND_COMMAND, "geometry_msgs/msg/PointStamped")
    topic.publish(roslibpy.Message(POINT_STAMPED))
    (command,) = commands.wait(lambda m: len(m) >= 1, "the hand command on the bus")
    assert command == POINT_STAMPED


def test_a_client_that_leaves_out_the_stamp_gets_rosbridges_defaults(
    bus: InProcessBus, ros: roslibpy.Ros
) -> None:
    commands = bus_inbox(bus, HAND_COMMAND)
    topic = roslibpy.Topic(ros, HAND_COMMAND, "geometry_msgs/msg/PointStamped")
    topic.publish(roslibpy.Message({"header": {}, "point": POINT_STAMPED["point"]}))
    (command,) = commands.wait(lambda m: len(m) >= 1, "the hand command on the bus")
    assert command == {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "world"},
        "point": POINT_STAMPED["point"],
    }


def test_a_bad_publish_gets_an_error_and_nothing_reaches_the_bus(
    bus: InProcessBus, manager: TaskTreeManager, raw: Raw
) -> None:
    commands, states = bus_inbox(bus, HAND_COMMAND), bus_inbox(bus, STATE)
    bad_messages = {
        "no point": {"header": POINT_STAMPED["header"]},
        "no header": {"point": POINT_STAMPED["point"]},
        "a string for x": {**POINT_STAMPED, "point": {"x": "0.1", "y": 0.0, "z": 0.0}},
        "no z": {**POINT_STAMPED, "point": {"x": 0.1, "y": 0.0}},
        "an extra field": {**POINT_STAMPED, "confidence": 1.0},
        "a bad stamp": {**POINT_STAMPED, "header": {"stamp": {"sec": 1, "nanosec": -1}}},
        "not an object": [0.1, 0.2, 0.3],
    }
    for n, (what, msg) in enumerate(bad_messages.items()):
        raw.send({"op": "publish", "id": f"bad-{n}", "topic": HAND_COMMAND, "msg": msg})
        status = raw.recv_op("status")
        assert (status["level"], status.get("id")) == ("error", f"bad-{n}"), what
        assert "PointStamped" in status["msg"], (what, status["msg"])
    # NaN is not JSON, and an infinite number does not fit: refused before anything is read.
    for point in ('{"x": NaN, "y": 0, "z": 0}', '{"x": 1e999, "y": 0, "z": 0}'):
        raw.send(f'{{"op": "publish", "topic": "/hand/command", "msg": {{"point": {point}}}}}')
        status = raw.recv_op("status")
        assert status["level"] == "error"
        assert "expected a JSON object" in status["msg"]

    raw.send({"op": "publish", "id": "state", "topic": STATE, "msg": {"data": "{}"}})
    status = raw.recv_op("status")
    assert status["id"] == "state"
    assert "may not publish" in status["msg"]
    assert HAND_COMMAND in status["msg"]
    raw.send({"op": "advertise", "id": "adv", "topic": STATE, "type": "std_msgs/String"})
    assert "may not publish" in raw.recv_op("status")["msg"]
    raw.send({"op": "advertise", "id": "wrong", "topic": HAND_COMMAND, "type": "std_msgs/String"})
    assert "geometry_msgs/PointStamped" in raw.recv_op("status")["msg"]

    # A good publish after them all: it arrives, and it is the only one that did.
    raw.send({"op": "publish", "topic": HAND_COMMAND, "msg": POINT_STAMPED})
    commands.wait(lambda m: len(m) >= 1, "the good command")
    assert commands.items == [POINT_STAMPED]
    assert states.items == []
    assert manager.version == 0


# -- protocol errors over a raw WebSocket ---------------------------------------------------


@pytest.mark.parametrize(
    ("message", "expected"),
    [
        ("{not json", "not valid JSON"),
        ("[1, 2, 3]", "JSON object"),
        ({"topic": STATE}, "has no 'op'"),
        ({"op": "fly", "id": "f1"}, "unknown op 'fly'"),
        ({"op": "subscribe", "id": "s1"}, "subscribe needs 'topic'"),
        ({"op": "subscribe", "id": "s2", "topic": "/nowhere"}, "unknown topic '/nowhere'"),
        ({"op": "subscribe", "id": "s3", "topic": "no slash"}, "look like '/task_tree/state'"),
        ({"op": "subscribe", "topic": STATE, "type": "std_msgs/Int32"}, "carries std_msgs/String"),
        ({"op": "subscribe", "topic": STATE, "throttle_rate": -5}, "'throttle_rate' must be"),
        ({"op": "subscribe", "topic": STATE, "compression": "png"}, "compression 'png'"),
        ({"op": "subscribe", "topic": "/social_force/"}, "look like"),
        ({"op": "unsubscribe"}, "unsubscribe needs 'topic'"),
        ({"op": "publish", "topic": HAND_COMMAND}, "needs 'msg'"),
        ({"op": "advertise", "topic": HAND_COMMAND}, "needs 'type'"),
        ({"op": "call_service", "id": "c1"}, "call_service needs 'service'"),
        ({"op": "call_service", "service": "/task_tree/adjust", "args": [1]}, "'args' must be"),
        ({"op": "set_level", "level": "loud"}, "'level' must be one of"),
        ({"op": "subscribe", "id": {"no": "dicts"}, "topic": STATE}, "'id' must be"),
        (b'{"op": "subscribe", "topic": "/task_tree/state"}', "binary"),
    ],
)
def test_a_bad_message_gets_an_error_status_and_the_connection_stays_open(
    raw: Raw, gateway: RosbridgeGateway, message: dict[str, Any] | str | bytes, expected: str
) -> None:
    raw.send(message)
    status = raw.recv_op("status")
    assert status["level"] == "error"
    assert expected in status["msg"], status["msg"]
    if isinstance(message, dict) and isinstance(message.get("id"), str):
        assert status["id"] == message["id"]
    assert all(s.subscriptions == () for s in gateway.client_stats())
    # Still open and working.
    raw.send({"op": "call_service", "id": "after", "service": "/nothing/here"})
    assert raw.recv_op("service_response") == {
        "op": "service_response",
        "service": "/nothing/here",
        "values": raw_values_for_unknown_service(),
        "result": False,
        "id": "after",
    }


def raw_values_for_unknown_service() -> str:
    return (
        "call_service: unknown service '/nothing/here'; the services open to clients are "
        "/task_tree/adjust, /task_tree/get"
    )


def test_call_service_over_a_raw_websocket_carries_the_id(
    manager: TaskTreeManager, raw: Raw
) -> None:
    args = {"op": "claim", "node": "place_top", "agent": "human", "request_id": "r-1"}
    raw.send({"op": "call_service", "id": "call-7", "service": "/task_tree/adjust", "args": args})
    response = raw.recv_op("service_response")
    assert response["id"] == "call-7"
    assert response["service"] == "/task_tree/adjust"
    assert response["result"] is True
    assert response["values"] == {"ok": True, "error": "", "version": 1, "code": "", "reason": ""}
    raw.send({"op": "call_service", "id": 8, "service": "/task_tree/get"})
    got = raw.recv_op("service_response")
    assert (got["id"], got["result"], got["values"]["version"]) == (8, True, 1)


def test_subscriptions_follow_rosbridge_ids_and_unsubscribe_stops_them(
    bus: InProcessBus, gateway: RosbridgeGateway, raw: Raw
) -> None:
    decision = "/planner/decision"
    raw.send({"op": "subscribe", "id": "a", "topic": decision})
    raw.send({"op": "subscribe", "id": "b", "topic": decision, "type": "std_msgs/String"})
    raw.send({"op": "subscribe", "id": "f", "topic": "/social_force/human"})
    wait_for(subscribed(gateway, "/social_force/human"), "the subscriptions")
    bus.publish(decision, b'{"n": 1}')
    bus.publish("/social_force/human", b'{"agent": "human"}')
    bus.publish("/social_force/robot", b'{"agent": "robot"}')  # not subscribed
    first, second = raw.recv(), raw.recv()
    assert first == {"op": "publish", "topic": decision, "msg": {"data": '{"n": 1}'}}
    assert second["topic"] == "/social_force/human"

    raw.send({"op": "unsubscribe", "id": "a", "topic": decision})  # "b" still holds it
    raw.send({"op": "unsubscribe", "topic": "/social_force/human"})
    wait_for(
        lambda: "/social_force/human" not in gateway.client_stats()[-1].subscriptions,
        "the unsubscription",
    )
    bus.publish("/social_force/human", b"{}")
    bus.publish(decision, b'{"n": 2}')
    assert raw.recv()["msg"] == {"data": '{"n": 2}'}
    raw.send({"op": "unsubscribe", "id": "b", "topic": decision})
    wait_for(lambda: gateway.client_stats()[-1].subscriptions == (), "no subscriptions left")
    bus.publish(decision, b'{"n": 3}')
    # Warnings are off by default (rosbridge's level is error); turn them on to see one.
    raw.send({"op": "set_level", "level": "warning"})
    raw.send({"op": "unsubscribe", "id": "zz", "topic": decision})
    warning = raw.recv()
    assert (warning["op"], warning["level"]) == ("status", "warning")
    assert "not subscribed" in warning["msg"]


def test_throttle_rate_thins_a_visual_topic_and_bad_bus_payloads_are_skipped(
    bus: InProcessBus, gateway: RosbridgeGateway, raw: Raw
) -> None:
    decision = "/planner/decision"
    raw.send({"op": "subscribe", "topic": decision, "throttle_rate": 60_000})
    raw.send({"op": "subscribe", "topic": HAND_TOPIC})
    wait_for(subscribed(gateway, HAND_TOPIC), "the subscriptions")
    for n in range(3):
        bus.publish(decision, b'{"n": %d}' % n)
    bus.publish(HAND_TOPIC, b'{"not": "a hand"}', lossy=True)
    bus.publish(HAND_TOPIC, encode(hand(0.0, 0.0, 0.0)), lossy=True)
    first, second = raw.recv(), raw.recv()
    assert first["msg"] == {"data": '{"n": 0}'}  # the next two came within the 60 s
    assert second["topic"] == HAND_TOPIC
    assert second["msg"]["point"] == {"x": 0.0, "y": 0.0, "z": 0.0}


def test_closing_the_gateway_closes_its_clients(bus: InProcessBus) -> None:
    gateway = RosbridgeGateway(bus)
    with RosbridgeServer(gateway, port=0, close_timeout=0.2) as server:
        client = Raw(server.url)
        client.send({"op": "subscribe", "topic": STATE})
        wait_for(subscribed(gateway, STATE), "the subscription")
        gateway.close()
        with pytest.raises(ConnectionClosed):
            client.recv()
        assert client.ws.close_code == 1001
        client.close()
        with pytest.raises(InvalidStatus) as refused, connect(server.url):  # nor new ones
            pass
        assert refused.value.response.status_code == 503


def test_the_server_answers_only_at_the_root_path(server: RosbridgeServer) -> None:
    with pytest.raises(InvalidStatus) as refused, connect(server.url + "elsewhere"):
        pass
    assert refused.value.response.status_code == 404


# -- backpressure -----------------------------------------------------------------------------


def test_a_stalled_client_never_slows_the_publisher_and_loses_its_oldest_visual_messages(
    bus: InProcessBus, gateway: RosbridgeGateway, server: RosbridgeServer
) -> None:
    topic, total = "/kinect/points", 10_000
    stalled = Stalled(server.port, [topic])
    try:
        wait_for(subscribed(gateway, topic), "the stalled client's subscription")
        client = newest_client(gateway)
        payloads = [json.dumps({"seq": i, "points": "x" * 2000}).encode() for i in range(total)]
        start = time.perf_counter()
        for payload in payloads:
            bus.publish(topic, payload, lossy=True)
        elapsed = time.perf_counter() - start
        assert elapsed < 2.0, f"{total} publishes took {elapsed:.2f} s"

        stats = stats_of(gateway, client)
        assert stats.dropped > 0
        assert stats.open
        assert not stats.disconnected
        assert stats.pending <= gateway.queue_size
        assert stats.sent + stats.dropped + stats.pending == total

        # Once it reads again, it catches up to the newest message: the oldest were dropped.
        seqs = []
        while not seqs or seqs[-1] != total - 1:
            opcode, frame = stalled.frame()
            assert opcode == 0x1
            seqs.append(json.loads(json.loads(frame)["msg"]["data"])["seq"])
        assert seqs == sorted(seqs)
        assert len(seqs) < total
    finally:
        stalled.close()


def test_a_client_too_slow_for_a_reliable_topic_is_disconnected_and_the_others_keep_up(
    bus: InProcessBus, gateway: RosbridgeGateway, server: RosbridgeServer, ros: roslibpy.Ros
) -> None:
    topic = "/scenario/events"
    good = Inbox()
    roslibpy.Topic(ros, topic, "std_msgs/String").subscribe(good)
    stalled = Stalled(server.port, [topic])
    try:
        wait_for(subscribed(gateway, topic, clients=2), "both subscriptions")
        slow = newest_client(gateway)
        pad = "e" * 4000
        sent = 0
        for _ in range(200):
            for _ in range(8):
                bus.publish(topic, json.dumps({"seq": sent, "pad": pad}).encode())
                sent += 1
            good.wait(lambda m, n=sent: len(m) >= n, f"{sent} events at the good client")
            if stats_of(gateway, slow).disconnected:
                break
        stats = stats_of(gateway, slow)
        assert stats.disconnected
        assert topic in stats.close_reason
        assert stats.dropped == 0
        wait_for(lambda: gateway.slow_disconnects == 1, "the disconnection to be counted")
        assert stalled.read_until_closed() in (None, 1008)

        # The well-behaved client goes on, with every event in order.
        for _ in range(5):
            bus.publish(topic, json.dumps({"seq": sent, "pad": pad}).encode())
            sent += 1
        events = good.wait(lambda m: len(m) >= sent, "the events after the disconnection")
        assert [e["seq"] for e in data_of(events)] == list(range(sent))
        (good_stats,) = [s for s in gateway.client_stats() if s.open]
        assert (good_stats.dropped, good_stats.disconnected) == (0, False)
    finally:
        stalled.close()


def test_client_queues_drop_oldest_per_topic_and_overflow_reliable_once() -> None:
    wakes = Inbox()
    visual = TopicSpec("/workbench/state", STRING)
    session = ClientSession(1, "test", queue_size=4, reliable_queue_size=2, wake=lambda: wakes(1))
    for i in range(6):
        session.push_visual(Frame("/workbench/state", visual, b"w%d" % i), queue_length=2)
    session.push_visual(Frame("/kinect/points", visual, b"k"))
    assert len(wakes.items) == 1  # one wake-up for the whole burst
    texts = [json.loads(frame)["msg"]["data"] for frame in session.pull()]
    assert texts == ["w4", "w5", "k"]
    assert session.stats().dropped == 4

    reliable = TopicSpec("/task_tree/events", STRING, reliable=True)
    assert session.push_reliable(Frame("/task_tree/events", reliable, b"e0"))
    assert session.push_reliable(Frame("/task_tree/events", reliable, b"e1"))
    assert not session.push_reliable(Frame("/task_tree/events", reliable, b"e2"))
    assert session.close_request is not None
    assert session.close_request[0] == 1008
    assert not session.push_reliable(Frame("/task_tree/events", reliable, b"e3"))
    assert session.pull() == []


# -- the server itself -------------------------------------------------------------------------


def test_listening_beyond_loopback_needs_a_token(gateway: RosbridgeGateway) -> None:
    for host in ("0.0.0.0", "::", "", "192.168.1.20", "workbench.local"):
        with pytest.raises(ValueError, match="--token"):
            RosbridgeServer(gateway, host=host, port=0)
    with pytest.raises(ValueError, match="--token"):
        serve_rosbridge(gateway, "0.0.0.0", 0)
    with pytest.raises(ValueError, match="token"):
        RosbridgeServer(gateway, host="0.0.0.0", port=0, token="short")
    RosbridgeServer(gateway, host="0.0.0.0", port=0, token="long-enough-secret")  # not started


def test_a_server_with_a_token_refuses_clients_without_it(gateway: RosbridgeGateway) -> None:
    with RosbridgeServer(gateway, port=0, token="s3cret-token") as server:
        with pytest.raises(InvalidStatus) as refused, connect(server.url):
            pass
        assert refused.value.response.status_code == 401
        with pytest.raises(InvalidStatus), connect(server.url + "?token=wrong-token"):
            pass
        with connect(server.url + "?token=s3cret-token", open_timeout=DEADLINE) as ws:
            ws.send(json.dumps({"op": "fly"}))
            assert json.loads(ws.recv(timeout=DEADLINE))["op"] == "status"
        bearer = {"Authorization": "Bearer s3cret-token"}
        with connect(server.url, additional_headers=bearer, open_timeout=DEADLINE):
            pass


def test_port_zero_picks_a_free_port_and_stopping_leaves_nothing_behind(bus: InProcessBus) -> None:
    before = {t.name for t in threading.enumerate()}
    gateway = RosbridgeGateway(bus, topics=DEFAULT_TOPICS)
    server = serve_rosbridge(gateway, port=0, close_timeout=0.2)
    port = server.port
    assert port != 0
    assert server.url == f"ws://127.0.0.1:{port}/"
    client = Raw(server.url)
    client.send({"op": "call_service", "id": 1, "service": "/task_tree/get"})
    assert client.recv_op("service_response")["result"] is False  # no manager on this bus
    stalled = Stalled(port, ["/task_tree/state"])
    server.stop()
    with pytest.raises(ConnectionClosed):
        client.recv(timeout=DEADLINE)
    client.close()
    stalled.close()
    gateway.close()
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", port), timeout=1).close()
    leftover = {t.name for t in threading.enumerate()} - before
    assert not {name for name in leftover if "rosbridge" in name}, leftover


def test_the_server_is_an_async_context_manager(gateway: RosbridgeGateway) -> None:
    async def main() -> int:
        async with RosbridgeServer(gateway, port=0) as server:
            await asyncio.to_thread(Raw(server.url).close)
            return server.port

    assert asyncio.run(main()) > 0


# -- found in review ------------------------------------------------------------------------


def test_pages_from_other_origins_may_not_connect(gateway: RosbridgeGateway) -> None:
    """Any page the user visits may try ws://127.0.0.1:9090/: only the UI's origin gets in."""
    ui = "http://127.0.0.1:8080"
    with RosbridgeServer(gateway, port=0, allowed_origins=[ui]) as server:
        with pytest.raises(InvalidStatus) as refused:
            connect(server.url, origin="http://evil.example", open_timeout=DEADLINE)  # type: ignore[arg-type]
        assert refused.value.response.status_code == 403
        with connect(server.url, origin=ui, open_timeout=DEADLINE) as page:  # type: ignore[arg-type]
            page.send(json.dumps({"op": "call_service", "service": "/nope", "id": "x"}))
            assert json.loads(page.recv(timeout=DEADLINE))["id"] == "x"
        with connect(server.url, open_timeout=DEADLINE):  # roslibpy and friends send no Origin
            pass


def test_an_absurd_number_is_refused_with_a_status_and_the_connection_stays(raw: Raw) -> None:
    raw.send('{"op": "subscribe", "topic": "/hand/position", "throttle_rate": 1' + "0" * 400 + "}")
    status = raw.recv_op("status")
    assert status["level"] == "error"
    assert "throttle_rate" in status["msg"]
    raw.send({"op": "subscribe", "topic": "/hand/position", "id": "ok"})
    raw.send({"op": "bogus", "id": "still-open"})
    assert raw.recv_op("status")["id"] == "still-open"


def test_the_planner_status_reaches_a_rosbridge_client(
    bus: InProcessBus, gateway: RosbridgeGateway, ros: roslibpy.Ros
) -> None:
    topic = "/planner/status"
    inbox = Inbox()
    roslibpy.Topic(ros, topic, "std_msgs/String").subscribe(inbox)
    wait_for(subscribed(gateway, topic), "the subscription")
    bus.publish(
        topic, json.dumps({"agent": "robot", "stale": True, "t": 3.2, "age": 0.16}).encode()
    )
    (status,) = data_of(inbox.wait(lambda m: len(m) >= 1, "the stale status"))
    assert status == {"agent": "robot", "stale": True, "t": 3.2, "age": 0.16}


# -- the typed topics ----------------------------------------------------------------------


def test_the_typed_topics_arrive_as_their_ros_messages(
    bus: InProcessBus, gateway: RosbridgeGateway, ros: roslibpy.Ros
) -> None:
    from cobench.runtime.recording.shapes import joint_state, tf_message, transform

    joints = joint_state(
        1.5, ["left_arm_joint_1", "left_arm_finger_l"], [0.5, 0.01], [0, 0], [0, 0]
    )
    hand_frame = transform(1.5, "world", "hand", [0.1, -0.3, 0.12], [1.0, 0.0, 0.0, 0.0])
    cases = {
        "/joint_states": ("sensor_msgs/msg/JointState", joints),
        "/tf": ("tf2_msgs/TFMessage", tf_message([hand_frame])),
    }
    inboxes = {}
    for topic, (ros_type, _) in cases.items():
        inboxes[topic] = Inbox()
        roslibpy.Topic(ros, topic, ros_type).subscribe(inboxes[topic])
        wait_for(subscribed(gateway, topic), f"the {topic} subscription")
    for topic, (_, message) in cases.items():
        bus.publish(topic, encode(message), lossy=True)
    for topic, (_, message) in cases.items():
        (received,) = inboxes[topic].wait(lambda m: len(m) >= 1, topic)
        assert received == json.loads(encode(message)), topic
    assert received["transforms"][0]["child_frame_id"] == "hand"


def test_the_force_marker_is_its_own_type_inside_the_string_family(raw: Raw) -> None:
    raw.send({"op": "subscribe", "topic": "/social_force/human/marker", "type": "std_msgs/String"})
    status = raw.recv_op("status")
    assert "visualization_msgs/MarkerArray" in status["msg"], status["msg"]
    raw.send({"op": "subscribe", "topic": "/social_force/robot", "type": "std_msgs/String"})
    raw.send({"op": "publish", "topic": "/joint_states", "msg": {"name": []}})
    status = raw.recv_op("status")  # the family still takes strings; typed topics are out only
    assert "/joint_states" in status["msg"], status["msg"]


def test_the_kinect_cloud_is_also_a_point_cloud2_for_a_client_that_asks(
    bus: InProcessBus, gateway: RosbridgeGateway, ros: roslibpy.Ros, raw: Raw
) -> None:
    cloud = {
        "t": 2.25,
        "frame_id": "world",
        "points": [[0.1, -0.2, 0.05], [0.3, 0.0, 0.01]],
        "colors": [[255, 0, 0], [0, 128, 255]],
    }
    typed = Inbox()
    roslibpy.Topic(ros, "/kinect/points", "sensor_msgs/msg/PointCloud2").subscribe(typed)
    raw.send({"op": "subscribe", "topic": "/kinect/points", "type": "std_msgs/String"})
    wait_for(subscribed(gateway, "/kinect/points", clients=2), "both subscriptions")
    bus.publish("/kinect/points", encode(cloud), lossy=True)
    (msg,) = typed.wait(lambda m: len(m) >= 1, "the cloud")
    assert msg["header"] == {"stamp": {"sec": 2, "nanosec": 250_000_000}, "frame_id": "world"}
    assert (msg["width"], msg["height"], msg["point_step"]) == (2, 1, 16)
    assert [f["name"] for f in msg["fields"]] == ["x", "y", "z", "rgb"]
    rows = np.frombuffer(base64.b64decode(msg["data"]), dtype="<f4").reshape(2, 4)
    np.testing.assert_allclose(rows[:, :3], np.array(cloud["points"]), atol=1e-6)
    assert rows[1, 3:].view("<u4")[0] == (0 << 16) | (128 << 8) | 255
    text = raw.recv_op("publish")  # the other client still gets the JSON text
    assert json.loads(text["msg"]["data"])["points"] == cloud["points"]
    raw.send({"op": "subscribe", "topic": "/kinect/points", "type": "sensor_msgs/PointCloud2"})
    assert "already subscribed to /kinect/points as std_msgs/String" in raw.recv_op("status")["msg"]
