"""The emergency stop on the bus (``cobench.runtime.executive.emergency``): the arm owner's
node takes ``/emergency_stop`` and ``/emergency_stop/release`` into its latch, refusing a
``false`` and anything malformed without a change, publishes ``/emergency_stop/state``,
engages when the executive's heartbeat is lost and on ``SIGUSR1``; over a real Zenoh bus on
loopback ``cobench estop`` engages, releases by name and shows it."""

from __future__ import annotations

import json
import os
import signal
import threading
from collections.abc import Iterator
from typing import Any

import pytest
from prochelpers import loopback, wait_for

from cobench.apps.cli.parser import main
from cobench.robot.estop import EStopLatch, EStopParams
from cobench.runtime.bus import InProcessBus
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.executive.emergency import (
    HEARTBEAT_TOPIC,
    RELEASE_TOPIC,
    STATE_TOPIC,
    STOP_TOPIC,
    EmergencyStopNode,
    HeartbeatPublisher,
    StopMirror,
    install_stop_signal,
    release_payload,
    stop_payload,
)
from cobench.runtime.rosbridge.messages import (
    BOOL,
    CLIENT_TOPICS,
    DEFAULT_TOPICS,
    STRING,
    find_topic,
    from_ros,
    to_ros,
)
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions


class Clock:
    """A clock the test sets."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class Owner:
    """A node on an in-process bus, its fake clock and every state it published."""

    def __init__(self, *, timeout: float = 0.5) -> None:
        self.bus = InProcessBus()
        self.clock = Clock()
        self.latch = EStopLatch(EStopParams(heartbeat_timeout=timeout))
        self.states: list[dict[str, Any]] = []
        self.bus.subscribe(STATE_TOPIC, lambda payload: self.states.append(decode(payload)))
        self.node = EmergencyStopNode(
            self.bus, self.latch, owner="test", clock=self.clock, period=0.005, state_period=60.0
        ).start()

    def close(self) -> None:
        self.node.close()
        self.bus.close()


@pytest.fixture
def owner() -> Iterator[Owner]:
    made = Owner()
    yield made
    made.close()


def test_the_topic_engages_and_only_a_named_release_lets_go(owner: Owner) -> None:
    assert owner.states[-1]["engaged"] is False  # published at start
    owner.bus.publish(STOP_TOPIC, b'{"data": true}')
    assert owner.latch.engaged
    state = owner.states[-1]
    assert (state["state"], state["source"], state["owner"]) == ("engaged", "topic", "test")
    assert state["since"] is not None
    for refused in (
        b'{"data": false}',  # "not stopped" is no release
        b'{"by": ""}',
        b'{"by": "  "}',
        b'{"by": 7}',
        b'{"by": "alice", "why": "done"}',
        b"not json",
    ):
        topic = STOP_TOPIC if b"data" in refused else RELEASE_TOPIC
        seen = len(owner.states)
        owner.bus.publish(topic, refused)
        assert owner.latch.engaged, refused
        assert owner.latch.engagements == 1
        assert len(owner.states) == seen + 1
        assert owner.states[-1]["engaged"] is True
        assert owner.states[-1]["refused"], refused
    owner.bus.publish(RELEASE_TOPIC, release_payload("alice"))
    assert not owner.latch.engaged
    state = owner.states[-1]
    assert (state["state"], state["released_by"], state["refused"]) == ("released", "alice", None)
    assert state["released_at"] is not None


def test_a_false_says_how_to_release(owner: Owner) -> None:
    owner.bus.publish(STOP_TOPIC, b'{"data": true}')
    owner.bus.publish(STOP_TOPIC, b'{"data": false}')
    assert owner.latch.engaged
    assert RELEASE_TOPIC in owner.states[-1]["refused"]


@pytest.mark.parametrize("bad", [b'{"data": 1}', b'{"data": "true"}', b"{}", b"[true]", b"true"])
def test_a_malformed_stop_is_refused_and_changes_nothing(owner: Owner, bad: bytes) -> None:
    owner.bus.publish(STOP_TOPIC, bad)
    assert not owner.latch.engaged
    assert owner.latch.engagements == 0
    assert "expected" in owner.states[-1]["refused"]


def test_a_release_without_a_person_is_refused_before_it_is_sent() -> None:
    for nobody in ("", "   ", "a\nb"):
        with pytest.raises(ValueError, match="person"):
            release_payload(nobody)


def test_a_lost_heartbeat_engages_the_stop(owner: Owner) -> None:
    beats = HeartbeatPublisher(owner.bus, clock=owner.clock)
    owner.bus.publish(HEARTBEAT_TOPIC, b'{"seq": "x"}')  # malformed: not a heartbeat
    owner.clock.now = 5.0
    threading.Event().wait(0.05)
    assert not owner.latch.watching
    assert not owner.latch.engaged
    for k in range(6):  # about 10 Hz for half a second
        owner.clock.now = 5.0 + 0.101 * k
        assert beats.beat()
        assert not beats.beat()  # at most one per period
    assert beats.seq == 6
    last = owner.clock.now
    owner.clock.now = last + 0.45  # in time
    threading.Event().wait(0.05)
    assert not owner.latch.engaged
    owner.clock.now = last + 0.55
    wait_for(lambda: owner.latch.engaged, 2.0, "the heartbeat's loss to engage the stop")
    assert owner.states[-1]["source"] == "heartbeat"


def test_sigusr1_engages_the_stop(owner: Owner) -> None:
    restore = install_stop_signal(lambda: owner.node.engage("signal"))
    try:
        os.kill(os.getpid(), signal.SIGUSR1)
        # the state goes out just after the latch engages: wait for what is read
        wait_for(
            lambda: owner.states[-1].get("source") == "signal", 5.0, "SIGUSR1's stop published"
        )
    finally:
        restore()
    assert owner.latch.engaged
    assert owner.states[-1]["source"] == "signal"
    assert signal.getsignal(signal.SIGUSR1) is signal.SIG_DFL


def test_an_executive_elsewhere_mirrors_the_owners_state(owner: Owner) -> None:
    mirror = StopMirror(owner.bus)
    try:
        owner.node.engage("button")
        assert mirror.engaged
        owner.bus.publish(STATE_TOPIC, b"garbage")
        assert mirror.engaged
        owner.node.release("alice")
        assert not mirror.engaged
    finally:
        mirror.close()


# -- over Zenoh, with the command -------------------------------------------------------------


def test_cobench_estop_engages_releases_by_name_and_shows_it_over_zenoh(
    capsys: pytest.CaptureFixture[str],
) -> None:
    endpoint = loopback()
    bus = ZenohBus(ZenohOptions(listen=(endpoint,)))
    latch = EStopLatch()
    node = EmergencyStopNode(bus, latch, owner="sim", state_period=0.2).start()
    try:
        assert main(["estop", "--connect", endpoint, "--timeout", "10"]) == 0
        assert latch.engaged
        assert latch.snapshot()["source"] == "topic"
        assert "ENGAGED (sim): by the topic" in capsys.readouterr().out
        assert main(["estop", "--connect", endpoint, "--release"]) == 2  # no --by: not sent
        assert "--by NAME" in capsys.readouterr().err
        assert main(["estop", "--connect", endpoint, "--release", "--by", " "]) == 2
        assert latch.engaged
        assert main(["estop", "--status", "--json", "--connect", endpoint, "--timeout", "10"]) == 0
        assert json.loads(capsys.readouterr().out)["engaged"] is True
        assert main(["estop", "--release", "--by", "alice", "--connect", endpoint]) == 0
        assert not latch.engaged
        assert latch.snapshot()["released_by"] == "alice"
        assert "released (sim): by alice" in capsys.readouterr().out
    finally:
        node.close()
        bus.close()
    assert main(["estop", "--connect", loopback(), "--timeout", "1"]) == 2  # nobody there
    assert "could not open" in capsys.readouterr().err


def test_a_state_from_another_process_reaches_a_subscriber_over_zenoh() -> None:
    endpoint = loopback()
    owner_bus = ZenohBus(ZenohOptions(listen=(endpoint,)))
    client = ZenohBus(ZenohOptions(connect=(endpoint,)))
    latch = EStopLatch()
    node = EmergencyStopNode(owner_bus, latch, owner="sim", state_period=0.1).start()
    states: list[dict[str, Any]] = []
    try:
        client.subscribe(STATE_TOPIC, lambda payload: states.append(decode(payload)))
        wait_for(lambda: bool(states), 10.0, "a periodic state")
        client.publish(STOP_TOPIC, encode({"data": True}))
        wait_for(lambda: latch.engaged, 10.0, "the stop over Zenoh")
        wait_for(lambda: states[-1]["engaged"] is True, 10.0, "the engaged state")
    finally:
        node.close()
        client.close()
        owner_bus.close()


# -- the gateway's side -----------------------------------------------------------------------


def test_the_gateway_bridges_the_stop_as_a_strict_bool_and_latches_the_state() -> None:
    stop = find_topic(CLIENT_TOPICS, STOP_TOPIC)
    assert stop is not None
    assert stop.type == BOOL
    release = find_topic(CLIENT_TOPICS, RELEASE_TOPIC)
    assert release is not None
    assert release.type == STRING
    state = find_topic(DEFAULT_TOPICS, STATE_TOPIC)
    assert state is not None
    assert state.latched
    assert state.reliable
    assert find_topic(CLIENT_TOPICS, STATE_TOPIC) is None  # pages may not forge the state
    assert from_ros("std_msgs/msg/Bool", {"data": True}) == stop_payload()
    assert to_ros(BOOL, stop_payload()) == {"data": True}
    for bad in ({"data": 1}, {"data": None}, {}, {"data": True, "by": "x"}, [True], "true"):
        with pytest.raises(MessageError, match=r'expected \{"data": true\} or \{"data": false\}'):
            from_ros(BOOL, bad)
    with pytest.raises(MessageError, match="std_msgs/Bool"):
        to_ros(BOOL, b'{"data": "yes"}')
