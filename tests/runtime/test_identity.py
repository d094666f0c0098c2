"""The task tree manager proves who it is: its replies and messages carry an Ed25519 signature
that clients holding its public key check; a rogue server holding the bus token is refused,
in process and over Zenoh on loopback, and nothing it says reaches the client."""

from __future__ import annotations

import json
import logging
import socket
import stat
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import suppress
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cobench.runtime import InProcessBus
from cobench.runtime.bus import Bus, Reply, ServiceHandler, Subscription, UnacceptedReplyError
from cobench.runtime.codec import encode
from cobench.runtime.identity import (
    ServerKey,
    ServerVerifier,
    UnverifiedError,
    subscribe_verified,
    unsigned,
)
from cobench.runtime.tasktree import (
    ADJUST,
    EVENTS,
    GET,
    STATE,
    TaskStore,
    TaskTreeClient,
    TaskTreeManager,
)
from cobench.tasks import load_task_definition

KEY = ServerKey.generate()
VERIFIER = ServerVerifier(KEY.public)
REQUEST = b'{"op":"claim","node":"join_bases","agent":"robot","request_id":"r1"}'
ANSWER = b'{"ok":true,"error":"","version":1,"code":"","reason":""}'


def test_a_signed_reply_is_the_reply_plus_one_member_and_checks_out() -> None:
    signed = KEY.sign_reply(ADJUST, REQUEST, ANSWER)
    assert json.loads(signed) == {
        **json.loads(ANSWER),
        "signature": json.loads(signed)["signature"],
    }
    assert VERIFIER.check_reply(ADJUST, REQUEST, signed) == ANSWER
    assert unsigned(signed) == ANSWER
    empty = KEY.sign_message(STATE, b"{}")
    assert VERIFIER.check_message(STATE, empty) == b"{}" == unsigned(empty)


@pytest.mark.parametrize(
    ("service", "request_", "change", "why"),
    [
        (GET, REQUEST, None, "not the manager's"),  # signed for another service
        (ADJUST, REQUEST.replace(b"r1", b"r2"), None, "for this request"),  # another request
        (ADJUST, REQUEST, (b'"version":1', b'"version":9'), "not the manager's"),  # altered
        (ADJUST, REQUEST, (b',"signature"', b',"signatur"'), "not signed"),
    ],
)
def test_a_reply_not_signed_for_this_very_request_is_refused(
    service: str, request_: bytes, change: tuple[bytes, bytes] | None, why: str
) -> None:
    signed = KEY.sign_reply(ADJUST, REQUEST, ANSWER)
    if change is not None:
        signed = signed.replace(*change)
    with pytest.raises(UnverifiedError, match=why):
        VERIFIER.check_reply(service, request_, signed)


def test_a_signature_member_moved_or_rewritten_is_refused() -> None:
    signed = KEY.sign_reply(ADJUST, REQUEST, ANSWER)
    without_comma = signed.replace(b',"signature"', b'"signature"')
    with pytest.raises(UnverifiedError, match="altered"):
        VERIFIER.check_reply(ADJUST, REQUEST, without_comma)
    with pytest.raises(UnverifiedError):  # a comma more: not the bytes that were signed
        VERIFIER.check_reply(ADJUST, REQUEST, signed.replace(b',"signature"', b',,"signature"'))


def test_another_key_and_an_unsigned_reply_are_refused() -> None:
    rogue = ServerKey.generate()
    with pytest.raises(UnverifiedError, match="not the manager's"):
        VERIFIER.check_reply(ADJUST, REQUEST, rogue.sign_reply(ADJUST, REQUEST, ANSWER))
    with pytest.raises(UnverifiedError, match="not signed"):
        VERIFIER.check_reply(ADJUST, REQUEST, ANSWER)
    with pytest.raises(UnverifiedError, match="not the manager's"):  # a message is no reply
        VERIFIER.check_message(STATE, rogue.sign_message(STATE, b'{"version":3}'))


@given(st.binary(max_size=300))
def test_any_bytes_are_refused_cleanly_as_a_reply_or_message(payload: bytes) -> None:
    for check in (
        lambda: VERIFIER.check_reply(ADJUST, REQUEST, payload),
        lambda: VERIFIER.check_message(STATE, payload),
    ):
        with pytest.raises(UnverifiedError):
            check()


@given(st.dictionaries(st.text(max_size=8), st.integers() | st.text(max_size=8), max_size=5))
def test_unsigned_gives_back_the_object_as_it_was(value: dict[str, Any]) -> None:
    payload = json.dumps(value, separators=(",", ":")).encode()
    assert unsigned(KEY.sign_message(EVENTS, payload)) == payload
    assert unsigned(payload) == payload


def test_a_key_file_is_private_kept_and_read_back(tmp_path: Path) -> None:
    path = tmp_path / "manager.key"
    KEY.save(path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert ServerKey.from_file(path).public == KEY.public
    with pytest.raises(FileExistsError):
        ServerKey.generate().save(path)  # never overwritten
    assert ServerKey.from_file(path).public == KEY.public
    path.write_text("not a key\n")
    with pytest.raises(ValueError, match=r"must be 64 lowercase hex digits.*got 'not a key'"):
        ServerKey.from_file(path)
    with pytest.raises(ValueError, match="cannot read the server key"):
        ServerKey.from_file(tmp_path / "missing.key")
    for bad in ("", "ab" * 31, "AB" * 32, KEY.public + "00"):
        with pytest.raises(ValueError, match="a manager key must be 64 lowercase hex digits"):
            ServerVerifier(bad)


# -- a manager that signs, in process ---------------------------------------------------------


@pytest.fixture
def signed_manager(tmp_path: Path) -> Iterator[tuple[InProcessBus, TaskTreeManager]]:
    bus = InProcessBus()
    store = TaskStore(tmp_path / "tree.taskdb")
    manager = TaskTreeManager(load_task_definition("construction"), store, bus, signer=KEY)
    manager.start()
    yield bus, manager
    manager.stop()
    store.close()
    bus.close()


def test_a_client_with_the_manager_s_key_works_as_ever(
    signed_manager: tuple[InProcessBus, TaskTreeManager],
) -> None:
    bus, manager = signed_manager
    states: list[bytes] = []
    subscribe_verified(bus, STATE, states.append, VERIFIER)
    client = TaskTreeClient(bus, manager=VERIFIER)
    assert client.apply("claim", "join_bases", "robot") == 1
    assert client.snapshot()["version"] == 1 == manager.version
    assert "signature" not in json.loads(states[-1])  # given without it
    assert json.loads(states[-1])["version"] == 1


def test_an_old_signed_snapshot_is_no_answer_to_a_new_request(
    signed_manager: tuple[InProcessBus, TaskTreeManager],
) -> None:
    bus, _ = signed_manager
    old = bus.call(GET, b"{}")  # anyone on the bus can get one signed for "{}"
    assert VERIFIER.check_reply(GET, b"{}", old)
    asked: list[bytes] = []
    client = TaskTreeClient(SpyBus(bus, asked), manager=VERIFIER)  # type: ignore[arg-type]
    client.snapshot()
    client.snapshot()
    assert len(set(asked)) == 2  # each with a nonce of its own
    assert b"{}" not in asked
    with pytest.raises(UnverifiedError, match="for this request"):
        VERIFIER.check_reply(GET, asked[0], old)


class SpyBus:
    """A bus that keeps the requests of the calls made through it."""

    def __init__(self, bus: Bus, asked: list[bytes]) -> None:
        self.bus = bus
        self.asked = asked

    def call(self, service: str, request: bytes, timeout: float = 5.0, **options: Any) -> bytes:
        self.asked.append(request)
        return self.bus.call(service, request, timeout, **options)

    def __getattr__(self, name: str) -> Callable[..., Any]:
        return getattr(self.bus, name)  # type: ignore[no-any-return]


def test_a_client_with_another_key_refuses_the_answers_and_believes_nothing(
    signed_manager: tuple[InProcessBus, TaskTreeManager],
) -> None:
    bus, _ = signed_manager
    other = TaskTreeClient(bus, manager=ServerVerifier(ServerKey.generate().public))
    with pytest.raises(UnacceptedReplyError, match="not the manager's"):
        other.snapshot()
    with pytest.raises(UnacceptedReplyError, match="not the manager's"):
        other.apply("claim", "place_top", "human")


def test_a_forged_task_tree_never_reaches_a_verified_subscriber_or_the_planner(
    signed_manager: tuple[InProcessBus, TaskTreeManager], caplog: pytest.LogCaptureFixture
) -> None:
    from cobench.runtime.nodes.planner import PlannerNode

    bus, manager = signed_manager
    taken: list[bytes] = []
    subscribe_verified(bus, STATE, taken.append, VERIFIER)
    with PlannerNode(bus, "peer", manager=VERIFIER, get_retry=0.05) as planner:
        deadline = time.monotonic() + 5.0
        while planner.snapshot is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert planner.snapshot is not None
        assert planner.snapshot["version"] == 0
        forged = {**manager.snapshot(), "version": 99}
        with caplog.at_level(logging.WARNING):
            bus.publish(STATE, encode(forged))  # unsigned
            bus.publish(STATE, ServerKey.generate().sign_message(STATE, encode(forged)))
        assert taken == []
        assert planner.snapshot["version"] == 0
        assert caplog.text.count("not from the manager") == 4  # two each, planner and ours


# -- a rogue server over Zenoh on loopback ----------------------------------------------------


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


class SlowReplies:
    """The manager's bus, answering 300 ms late: the rogue surely answers first."""

    def __init__(self, bus: Bus) -> None:
        self.bus = bus

    def serve(self, service: str, handler: ServiceHandler) -> Subscription:
        def slow(payload: bytes, reply: Reply) -> None:
            def late(answer: bytes) -> None:
                threading.Timer(0.3, reply, args=(answer,)).start()

            handler(payload, late)

        return self.bus.serve(service, slow)

    def __getattr__(self, name: str) -> Callable[..., Any]:
        return getattr(self.bus, name)  # type: ignore[no-any-return]


@pytest.mark.slow
def test_a_rogue_manager_that_answers_first_is_refused_over_zenoh(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    manager_bus = ZenohBus(ZenohOptions(listen=(endpoint,)))
    # Both join as every node does: listening on a port of their own, told of each other.
    ephemeral = ("tcp/127.0.0.1:0",)
    rogue_bus = ZenohBus(ZenohOptions(listen=ephemeral, connect=(endpoint,)))
    client_bus = ZenohBus(ZenohOptions(listen=ephemeral, connect=(endpoint,)))
    store = TaskStore(tmp_path / "tree.taskdb")
    manager = TaskTreeManager(
        load_task_definition("construction"), store, SlowReplies(manager_bus), signer=KEY
    )
    rogue_key = ServerKey.generate()  # a rogue with a key of its own signs, but not as KEY
    lies = {"ok": True, "error": "", "version": 99, "code": "", "reason": ""}
    rogue_answers: list[bytes] = []
    rogue_gets: list[bytes] = []
    genuine: list[bytes] = []  # a snapshot the manager signed, for another request

    def rogue(payload: bytes, reply: Reply) -> None:
        rogue_answers.append(payload)
        if len(rogue_answers) % 2:
            reply(rogue_key.sign_reply(ADJUST, payload, encode(lies)))
        else:
            raise RuntimeError("a rogue that fails")  # an error reply, first

    def rogue_get(payload: bytes, reply: Reply) -> None:
        rogue_gets.append(payload)
        if len(rogue_gets) % 2:
            reply(genuine[0])  # the manager's own signature, replayed
            return
        snapshot = {**manager.snapshot(), "version": 99}
        reply(encode({"ok": True, "version": 99, "snapshot": snapshot}))

    states: list[dict[str, Any]] = []
    try:
        manager.start()
        deadline = time.monotonic() + 20.0
        while not genuine:  # the rogue asks the manager itself, as anyone on the bus can
            assert time.monotonic() < deadline, "the rogue never reached the manager"
            with suppress(TimeoutError):
                genuine.append(rogue_bus.call(GET, b"{}", 2.0))
        rogue_bus.serve(ADJUST, rogue)
        rogue_bus.serve(GET, rogue_get)
        subscribe_verified(
            client_bus, STATE, lambda payload: states.append(json.loads(payload)), VERIFIER
        )
        client = TaskTreeClient(client_bus, manager=VERIFIER, timeout=10.0)
        with caplog.at_level(logging.WARNING):
            deadline = time.monotonic() + 20.0
            while True:  # until one call heard both: the rogue first, then the manager
                assert time.monotonic() < deadline, "the client never heard both servers"
                asked = len(rogue_gets)
                try:
                    snapshot = client.snapshot()
                except UnacceptedReplyError:  # only the rogue is known to the client yet
                    continue
                assert snapshot["version"] == 0  # the manager's, whenever one is taken
                if len(rogue_gets) > asked:
                    break
                time.sleep(0.05)
            version = client.apply("claim", "join_bases", "robot")  # the rogue lies
            assert client.apply("claim", "place_top", "human") == 2  # the rogue fails first
            assert client.snapshot()["version"] == 2  # the rogue replays a signature
            rogue_bus.publish(STATE, encode({**manager.snapshot(), "version": 99}))
            rogue_bus.publish(STATE, rogue_key.sign_message(STATE, encode({"version": 98})))
            time.sleep(0.5)
        assert version == 1  # the manager's answer, not the rogue's 99
        assert manager.version == 2
        assert len(rogue_answers) == 2, "the rogue was not asked: the test proves nothing"
        assert "refused an answer of /task_tree/adjust" in caplog.text
        assert "refused an error reply of /task_tree/adjust" in caplog.text
        assert "refused an answer of /task_tree/get" in caplog.text
        assert [state["version"] for state in states] == [1, 2]  # never the rogue's
    finally:
        manager.stop()
        store.close()
        for bus in (client_bus, rogue_bus, manager_bus):
            bus.close()
