"""Fuzzing the rosbridge gateway: malformed JSON, deep nesting, wrong types, huge fields and
floods, each refused with one ``status`` line that says what was wrong, nothing changed, no
traceback logged, and the server still serving.

The bulk of the cases go straight to ``RosbridgeGateway.receive`` (what the WebSocket server
calls for every text frame); the rest over a real server on 127.0.0.1 with a raw client.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from websockets.sync.client import ClientConnection, connect

from cobench.runtime import InProcessBus
from cobench.runtime.codec import MAX_DEPTH, MAX_MESSAGE_BYTES
from cobench.runtime.rosbridge.gateway import OPS, RosbridgeGateway, RosbridgeServer
from cobench.runtime.rosbridge.session import STATUS_LEVELS

DEADLINE = 5.0
STATE = "/task_tree/state"
HAND_COMMAND = "/hand/command"

FUZZ = settings(derandomize=True, database=None, max_examples=150, deadline=None)


class Logged(logging.Handler):
    """Every record at WARNING or above, with or without a traceback."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


@pytest.fixture(scope="module")
def bus() -> Iterator[InProcessBus]:
    bus = InProcessBus()
    yield bus
    bus.close()


@pytest.fixture(scope="module")
def gateway(bus: InProcessBus) -> Iterator[RosbridgeGateway]:
    with RosbridgeGateway(bus, queue_size=64, service_timeout=DEADLINE) as gateway:
        yield gateway


@pytest.fixture(scope="module")
def logged() -> Iterator[Logged]:
    handler = Logged()
    logger = logging.getLogger("cobench.runtime.rosbridge")
    logger.addHandler(handler)
    yield handler
    logger.removeHandler(handler)


def refusals(gateway: RosbridgeGateway, data: str | bytes) -> list[dict[str, Any]]:
    """What a fresh client (status level info: it gets every status) is sent for ``data``,
    checking that the message changed nothing of the client or of the gateway."""
    session = gateway.connect(lambda: None, peer="fuzz")
    session.status_level = STATUS_LEVELS["info"]
    bridged = set(gateway._bus_subscriptions)
    try:
        gateway.receive(session, data)
        assert session.subscriptions == {}
        assert session.advertised == {}
        assert set(gateway._bus_subscriptions) == bridged
        return [json.loads(frame) for frame in session.pull(1000)]
    finally:
        gateway.disconnect(session)


def assert_refused(replies: list[dict[str, Any]]) -> None:
    """One status line (plus, for a call, its failed service_response), saying what."""
    statuses = [reply for reply in replies if reply["op"] == "status"]
    assert len(statuses) == 1, replies
    (status,) = statuses
    assert status["level"] in ("warning", "error")
    text = status["msg"]
    assert isinstance(text, str)
    assert text.strip()
    assert "\n" not in text
    assert len(text) < 2000, text[:200]  # a client's megabyte is not echoed back
    for reply in replies:
        assert reply["op"] in ("status", "service_response"), reply
        if reply["op"] == "service_response":
            assert reply["result"] is False


# -- generators -------------------------------------------------------------------------------

FINITE = st.floats(allow_nan=False, allow_infinity=False)
"""Numbers JSON can carry (``json.dumps`` would write NaN and Infinity, which are not JSON)."""
JSON_SCALARS = st.none() | st.booleans() | st.integers() | FINITE | st.text(max_size=20)
JSON = st.recursive(
    JSON_SCALARS,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner),
    max_leaves=12,
)
NOT_A_NAME = (
    st.none()
    | st.booleans()
    | st.integers()
    | FINITE
    | st.lists(JSON_SCALARS, max_size=3)
    | st.dictionaries(st.text(max_size=5), JSON_SCALARS, max_size=3)
    | st.text(max_size=30).filter(lambda s: not s.startswith("/"))
    | st.just("")
    | st.just("/task_tree/state\n")
    | st.just("/" + "x" * 200_000)
    | st.sampled_from(["/nope", "/task_tree/../state", "//", "/9lives", "/robot/shutdown"])
)


def nested(depth: int) -> Any:
    value: Any = 0
    for _ in range(depth):
        value = [value]
    return value


def is_json(text: str) -> bool:
    """Standard JSON (``json.dumps`` writes NaN and Infinity, which are not)."""
    return "NaN" not in text and "Infinity" not in text


def not_json(text: str) -> bool:
    try:
        json.loads(text)
    except ValueError:
        return True
    return False


@FUZZ
@given(text=st.text(max_size=200).filter(not_json))
def test_text_that_is_not_json_is_refused(gateway: RosbridgeGateway, text: str) -> None:
    assert_refused(refusals(gateway, text))


@FUZZ
@given(value=JSON.filter(lambda v: not isinstance(v, dict)))
def test_json_that_is_not_an_object_is_refused(gateway: RosbridgeGateway, value: Any) -> None:
    assert_refused(refusals(gateway, json.dumps(value)))


@FUZZ
@given(
    op=JSON.filter(lambda v: v not in OPS),
    rest=st.dictionaries(st.sampled_from(["topic", "msg", "id", "type", "args"]), JSON),
)
def test_an_unknown_or_missing_op_is_refused(
    gateway: RosbridgeGateway, op: Any, rest: dict[str, Any]
) -> None:
    if isinstance(rest.get("id"), bool | float | list | dict):
        del rest["id"]
    replies = refusals(gateway, json.dumps({"op": op, **rest}))
    assert_refused(replies)
    assert "op" in replies[0]["msg"]


@FUZZ
@given(
    op=st.sampled_from(["subscribe", "unsubscribe", "advertise", "unadvertise", "publish"]),
    topic=NOT_A_NAME,
    rest=st.dictionaries(st.sampled_from(["msg", "type", "throttle_rate"]), JSON, max_size=2),
)
def test_a_topic_that_is_wrong_is_refused(
    gateway: RosbridgeGateway, op: str, topic: Any, rest: dict[str, Any]
) -> None:
    assert_refused(refusals(gateway, json.dumps({**rest, "op": op, "topic": topic})))


@FUZZ
@given(
    field=st.sampled_from(["throttle_rate", "queue_length", "compression", "type"]),
    value=JSON_SCALARS | st.lists(JSON_SCALARS, max_size=2) | st.just(2**63) | st.just(-1),
)
def test_a_subscribe_option_that_is_wrong_is_refused(
    gateway: RosbridgeGateway, field: str, value: Any
) -> None:
    good = {
        "throttle_rate": lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
        "queue_length": lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
        "compression": lambda v: v in (None, "none"),
        "type": lambda v: v in (None, "", "std_msgs/String", "std_msgs/msg/String"),
    }[field]
    if value is None or (good(value) and not (isinstance(value, int) and value > 2**31 - 1)):
        value = [value]  # a list is wrong for every one of them
    message = {"op": "subscribe", "topic": STATE, field: value}
    assert_refused(refusals(gateway, json.dumps(message)))


@FUZZ
@given(
    service=NOT_A_NAME | st.just("/task_tree/adjust "),
    args=JSON,
    bad_args=JSON.filter(
        lambda v: v is not None and not isinstance(v, dict) and is_json(json.dumps(v))
    ),
)
def test_a_call_to_a_wrong_service_or_with_wrong_args_is_refused(
    gateway: RosbridgeGateway, service: Any, args: Any, bad_args: Any
) -> None:
    for message in (
        {"op": "call_service", "service": service, "args": args, "id": "c1"},
        {"op": "call_service", "service": "/task_tree/get", "args": bad_args, "id": "c1"},
    ):
        replies = refusals(gateway, json.dumps(message))
        assert_refused(replies)
        # a call naming a service is answered as one too, so no client waits for it
        named = isinstance(message["service"], str) and message["service"] != ""
        expected = ["service_response", "status"] if named else ["status"]
        assert [reply["op"] for reply in replies] == expected
        assert all(reply.get("id") == "c1" for reply in replies)


@FUZZ
@given(
    msg=JSON.filter(lambda v: not (isinstance(v, dict) and "point" in v)),
)
def test_a_publish_of_a_wrong_message_is_refused_and_reaches_nothing(
    bus: InProcessBus, gateway: RosbridgeGateway, msg: Any
) -> None:
    topic = gateway.client_topics[0].name
    heard: list[bytes] = []
    subscription = bus.subscribe(topic, heard.append)
    try:
        message = {"op": "publish", "topic": topic, "msg": msg}
        assert_refused(refusals(gateway, json.dumps(message)))
    finally:
        subscription.close()
    assert heard == []


@FUZZ
@given(
    raw_id=st.booleans() | st.floats() | st.lists(JSON_SCALARS, max_size=2) | st.just({}),
    level=JSON.filter(lambda v: not isinstance(v, str) or v not in STATUS_LEVELS),
)
def test_a_wrong_id_or_level_is_refused(gateway: RosbridgeGateway, raw_id: Any, level: Any) -> None:
    assert_refused(refusals(gateway, json.dumps({"op": "subscribe", "topic": STATE, "id": raw_id})))
    assert_refused(refusals(gateway, json.dumps({"op": "set_level", "level": level})))


@settings(derandomize=True, database=None, max_examples=40, deadline=None)
@given(
    depth=st.integers(MAX_DEPTH + 1, 200_000),
    where=st.sampled_from(["top", "topic", "msg", "args", "id"]),
)
def test_nesting_deeper_than_the_limit_is_refused_saying_so(
    gateway: RosbridgeGateway, logged: Logged, depth: int, where: str
) -> None:
    logged.records.clear()
    deep = nested(depth)
    if where == "top":
        text = json.dumps(deep) if depth < 500 else "[" * depth + "0" + "]" * depth
    else:
        inner = "[" * depth + "0" + "]" * depth
        op = {"topic": "subscribe", "msg": "publish", "args": "call_service", "id": "subscribe"}
        text = f'{{"op": "{op[where]}", "topic": "{HAND_COMMAND}", "service": "/task_tree/get", '
        text += f'"{where}": {inner}}}'
    if len(text) > MAX_MESSAGE_BYTES:
        text = text[: MAX_MESSAGE_BYTES // 2] + text[-MAX_MESSAGE_BYTES // 2 :]
    replies = refusals(gateway, text)
    assert_refused(replies)
    status = next(reply for reply in replies if reply["op"] == "status")
    assert f"nested deeper than {MAX_DEPTH} levels" in status["msg"]
    assert logged.records == []  # no RecursionError traceback


@settings(derandomize=True, database=None, max_examples=20, deadline=None)
@given(
    size=st.integers(MAX_MESSAGE_BYTES + 1, 3 * MAX_MESSAGE_BYTES),
    field=st.sampled_from(["topic", "msg", "id"]),
)
def test_a_message_over_the_size_limit_is_refused_unread(
    gateway: RosbridgeGateway, size: int, field: str
) -> None:
    text = json.dumps({"op": "publish", field: "x" * size})
    replies = refusals(gateway, text)
    assert_refused(replies)
    assert "exceeds the limit" in replies[0]["msg"]


def test_text_that_python_cannot_encode_is_refused(gateway: RosbridgeGateway) -> None:
    # a lone surrogate: no WebSocket text frame can carry one, but a caller of receive might
    assert_refused(refusals(gateway, '{"op": "subscribe", "topic": "/a\ud800"}'))
    assert_refused(refusals(gateway, b'{"op": "subscribe"}'))


# -- a real server ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def server(gateway: RosbridgeGateway) -> Iterator[RosbridgeServer]:
    with RosbridgeServer(gateway, port=0, close_timeout=0.5) as server:
        yield server


@pytest.fixture
def client(server: RosbridgeServer) -> Iterator[ClientConnection]:
    with connect(server.url, open_timeout=DEADLINE, close_timeout=1) as ws:
        yield ws


def reply_to(ws: ClientConnection, message: str) -> dict[str, Any]:
    ws.send(message)
    answer: dict[str, Any] = json.loads(ws.recv(timeout=DEADLINE))
    return answer


def my_stats(gateway: RosbridgeGateway) -> Any:
    """The stats of the newest open client: the test's own."""
    return max((s for s in gateway.client_stats() if s.open), key=lambda s: s.client)


def still_serving(ws: ClientConnection) -> None:
    """A good request is still carried out: a subscription to the latched state."""
    ws.send(json.dumps({"op": "subscribe", "topic": STATE, "id": "ok"}))
    ws.send(json.dumps({"op": "unsubscribe", "topic": STATE, "id": "ok"}))
    ws.send(json.dumps({"op": "unsubscribe", "topic": STATE, "id": "ok"}))
    ws.send(json.dumps({"op": "set_level", "level": "warning"}))
    ws.send(json.dumps({"op": "unsubscribe", "topic": STATE}))
    answer = json.loads(ws.recv(timeout=DEADLINE))
    assert answer["op"] == "status", answer
    assert answer["msg"] == f"unsubscribe: not subscribed to {STATE!r}"  # the first went


def test_a_100000_deep_array_over_a_websocket_is_refused_without_a_traceback(
    client: ClientConnection, logged: Logged
) -> None:
    logged.records.clear()
    for text in ["[" * 100_000 + "]" * 100_000, ('{"a":' * 100_000) + "0" + "}" * 100_000]:
        answer = reply_to(client, text)
        assert answer["op"] == "status"
        assert answer["level"] == "error"
        assert f"nested deeper than {MAX_DEPTH} levels" in answer["msg"]
    assert logged.records == []
    still_serving(client)


@settings(derandomize=True, database=None, max_examples=60, deadline=None)
@given(message=st.text(max_size=100).filter(not_json) | JSON.map(json.dumps))
def test_bad_frames_over_a_websocket_each_get_one_line(
    server: RosbridgeServer, message: str
) -> None:
    with connect(server.url, open_timeout=DEADLINE, close_timeout=1) as ws:
        answer = reply_to(ws, message)
        assert answer["op"] == "status"
        assert answer["msg"].strip()
        assert "\n" not in answer["msg"]


def test_a_flood_of_bad_messages_is_answered_and_the_queues_stay_bounded(
    gateway: RosbridgeGateway, client: ClientConnection, logged: Logged
) -> None:
    logged.records.clear()
    count = 3000
    kinds = [
        "not json",
        "[" * 5000 + "]" * 5000,
        json.dumps({"op": "grab"}),
        json.dumps({"op": "subscribe", "topic": 7}),
        json.dumps({"op": "publish", "topic": HAND_COMMAND, "msg": {"data": 1}}),
        json.dumps({"op": "call_service", "service": "/robot/shutdown"}),
        json.dumps({"op": "subscribe", "topic": "/" + "y" * 10_000}),
    ]
    answers: list[dict[str, Any]] = []
    batch = 50  # fewer than the client's reliable queue holds: answers are never lost to it
    most_pending = 0
    calls = 0
    for start in range(0, count, batch):
        sent = [kinds[k % len(kinds)] for k in range(start, start + batch)]
        for text in sent:
            client.send(text)
        most_pending = max(most_pending, my_stats(gateway).pending)
        expected = len(sent) + sum("call_service" in text for text in sent)  # + its response
        calls += expected - len(sent)
        answers.extend(json.loads(client.recv(timeout=DEADLINE)) for _ in range(expected))
    assert most_pending <= gateway.reliable_queue_size
    statuses = [answer for answer in answers if answer["op"] == "status"]
    responses = [answer for answer in answers if answer["op"] == "service_response"]
    assert len(statuses) == count
    assert len(responses) == calls
    assert all(answer["result"] is False for answer in responses)
    assert all("\n" not in status["msg"] for status in statuses)
    mine = my_stats(gateway)
    assert mine.pending == 0
    assert mine.subscriptions == ()
    assert not mine.disconnected
    assert logged.records == []
    still_serving(client)


def test_a_flood_of_subscription_ids_is_capped(
    gateway: RosbridgeGateway, client: ClientConnection
) -> None:
    answers = []
    for start in range(0, 500, 50):  # read as it goes: a client that never reads is cut off
        for k in range(start, start + 50):
            client.send(json.dumps({"op": "subscribe", "topic": "/hand/position", "id": k}))
        refused = max(0, start + 50 - 64) - max(0, start - 64)
        answers += [json.loads(client.recv(timeout=DEADLINE)) for _ in range(refused)]
    assert len(answers) == 500 - 64
    assert all("64 subscriptions to /hand/position already" in a["msg"] for a in answers)
    mine = my_stats(gateway)
    assert mine.subscriptions == ("/hand/position",)
    session = gateway._sessions[mine.client]
    assert len(session.subscriptions["/hand/position"].ids) == 64
