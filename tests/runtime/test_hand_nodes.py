"""The hand tracker and social force nodes over the bus (in-process, and Zenoh on loopback)."""

from __future__ import annotations

import logging
import socket
import threading
import time
from collections.abc import Iterator

import msgspec
import numpy as np
import pytest

from cobench.perception import FakeCloudSource, HandTracker, PointCloud
from cobench.runtime import InProcessBus
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.nodes import (
    HAND_TOPIC,
    HandPosition,
    HandTrackerNode,
    Header,
    Point,
    SocialForceNode,
    Time,
    decode_hand_position,
    decode_social_force,
    social_force_topic,
)
from cobench.socialforce import Ellipse, SocialForceParams

FRAME = 1 / 30


def frames(path: list[tuple[float, float, float] | None], seed: int = 0) -> list[PointCloud]:
    return [cloud for cloud, _ in FakeCloudSource(path, np.random.default_rng(seed), rate=30.0)]


def sweep(n: int, x0: float = -0.2) -> list[tuple[float, float, float] | None]:
    return [(x0 + 0.01 * k, -0.1, 0.1) for k in range(n)]


def hand(t: float, x: float = 0.0, y: float = 0.0, confidence: float = 1.0, stale: bool = False):
    return HandPosition(Header(Time.from_seconds(t)), Point(x, y, 0.1), confidence, stale)


@pytest.fixture
def bus() -> Iterator[InProcessBus]:
    bus = InProcessBus()
    yield bus
    bus.close()


def collect(bus: InProcessBus, topic: str) -> list[bytes]:
    received: list[bytes] = []
    bus.subscribe(topic, received.append)
    return received


# -- messages -------------------------------------------------------------------------------


def test_hand_message_is_shaped_like_a_point_stamped() -> None:
    message = hand(12.25, 0.1, -0.2, 0.8)
    assert msgspec.json.decode(encode(message)) == {
        "header": {"stamp": {"sec": 12, "nanosec": 250_000_000}, "frame_id": "world"},
        "point": {"x": 0.1, "y": -0.2, "z": 0.1},
        "confidence": 0.8,
        "stale": False,
    }
    assert decode_hand_position(encode(message)) == message
    assert message.t == 12.25


def test_stamps_round_to_the_nanosecond_and_carry() -> None:
    assert Time.from_seconds(1.9999999999) == Time(2, 0)
    assert Time.from_seconds(-0.5) == Time(-1, 500_000_000)
    assert Time.from_seconds(3.000000001).seconds() == pytest.approx(3.000000001)
    with pytest.raises(ValueError, match="finite"):
        Time.from_seconds(float("inf"))


@pytest.mark.parametrize(
    "payload",
    [
        b"not json",
        b"{}",
        b'{"header": {"stamp": {"sec": 1, "nanosec": 0}}, "point": {"x": 0, "y": 0}, '
        b'"confidence": 1, "stale": false}',
        b'{"header": {"stamp": {"sec": 1, "nanosec": 2000000000}}, "point": '
        b'{"x": 0, "y": 0, "z": 0}, "confidence": 1, "stale": false}',
        b'{"header": {"stamp": {"sec": 1, "nanosec": 0}}, "point": {"x": 0, "y": 0, "z": 0}, '
        b'"confidence": 1.5, "stale": false}',
        b'{"header": {"stamp": {"sec": 1, "nanosec": 0}}, "point": {"x": 1e999, "y": 0, "z": 0}, '
        b'"confidence": 1, "stale": false}',
        b'{"header": {"stamp": {"sec": 1, "nanosec": 0}}, "point": {"x": "a", "y": 0, "z": 0}, '
        b'"confidence": 1, "stale": false}',
        # no stamp: bad input on the bus, not time 0
        b'{"header": {"frame_id": "world"}, "point": {"x": 0, "y": 0, "z": 0}, '
        b'"confidence": 1, "stale": false}',
        b'{"header": {"stamp": {"sec": 1}}, "point": {"x": 0, "y": 0, "z": 0}, '
        b'"confidence": 1, "stale": false}',
        # a field ROS's Header does not have
        b'{"header": {"stamp": {"sec": 1, "nanosec": 0}, "seq": 3}, "point": '
        b'{"x": 0, "y": 0, "z": 0}, "confidence": 1, "stale": false}',
    ],
)
def test_malformed_hand_messages_are_refused(payload: bytes) -> None:
    with pytest.raises(MessageError):
        decode_hand_position(payload)


def test_social_force_message_carries_the_ellipse_dict() -> None:
    from cobench.socialforce import SocialForceEstimator

    estimator = SocialForceEstimator()
    for k in range(6):
        estimator.add(k * FRAME, (0.01 * k, 0.002 * k * k))
    ellipse = estimator.ellipse()
    assert ellipse is not None
    bus = InProcessBus()
    node = SocialForceNode(bus)
    out = None
    for k in range(6):
        out = node.on_hand(hand(k * FRAME, 0.01 * k, 0.002 * k * k))
    assert out is not None
    assert out.ellipse is not None
    data = msgspec.json.decode(encode(out))
    assert set(data) == {"agent", "t", "ellipse", "newest"}
    assert data["newest"] == out.t  # the newest sample the estimate took: this one
    assert data["ellipse"] == ellipse.to_dict()
    assert Ellipse.from_dict(data["ellipse"]) == ellipse
    assert decode_social_force(encode(out)) == out
    bad = msgspec.json.encode(dict(data, ellipse=dict(data["ellipse"], axes=[1.0])))
    with pytest.raises(MessageError, match="disagree"):
        decode_social_force(bad)


def test_agent_names_must_fit_in_a_topic() -> None:
    assert social_force_topic("human") == "/social_force/human"
    with pytest.raises(ValueError, match="topic"):
        SocialForceNode(InProcessBus(), agent="the human")


# -- hand tracker node --------------------------------------------------------------------


def test_tracker_node_publishes_every_frame_once_the_hand_is_seen(bus: InProcessBus) -> None:
    received = collect(bus, HAND_TOPIC)
    node = HandTrackerNode(bus)
    clouds = frames([None, None, *sweep(5)])
    results = [node.on_cloud(c) for c in clouds]
    assert results[:2] == [None, None]  # nothing before the first detection
    assert len(received) == 5 == node.published
    messages = [decode_hand_position(p) for p in received]
    for message, cloud, x in zip(messages, clouds[2:], np.arange(5) * 0.01 - 0.2, strict=True):
        assert message.t == pytest.approx(cloud.t, abs=1e-9)
        assert message.header.frame_id == "world"
        assert not message.stale
        assert message.confidence > 0.5
        assert message.point.x == pytest.approx(x, abs=0.005)


def test_tracker_node_flags_stale_after_200_ms_and_repeats_the_last_point(
    bus: InProcessBus,
) -> None:
    received = collect(bus, HAND_TOPIC)
    node = HandTrackerNode(bus)
    clouds = frames([*sweep(3), *([None] * 10)])
    for cloud in clouds:
        node.on_cloud(cloud)
    messages = [decode_hand_position(p) for p in received]
    assert len(messages) == 13
    last_seen = messages[2]
    for message in messages[3:]:
        assert message.point == last_seen.point
        assert message.confidence == 0.0
        age = message.t - last_seen.t
        assert message.stale == (age >= 0.2 - 1e-9), age
    assert [m.stale for m in messages].count(True) == 5  # 6 to 10 frames (0.2-0.33 s) after


def test_tracker_node_pulls_from_a_frame_source(bus: InProcessBus) -> None:
    clouds = iter(frames([None, *sweep(3)]))
    node = HandTrackerNode(bus, HandTracker(), frame_source=lambda: next(clouds, None))
    assert node.step()
    assert node.last is None  # a frame without the hand, before any detection
    handled = 1
    while node.step():
        handled += 1
        assert node.last is not None
    assert handled == 4
    assert node.published == 3
    with pytest.raises(RuntimeError, match="frame_source"):
        HandTrackerNode(bus).step()


def test_tracker_node_drops_bad_frames_and_carries_on(
    bus: InProcessBus, caplog: pytest.LogCaptureFixture
) -> None:
    node = HandTrackerNode(bus)
    good = frames(sweep(2))
    assert node.on_cloud(good[1]) is not None
    with caplog.at_level(logging.WARNING):
        assert node.on_cloud(good[0]) is None  # older than the last
    assert "dropped a frame" in caplog.text
    assert node.dropped == 1
    later = PointCloud(good[1].xyz, good[1].rgb, good[1].t + FRAME)
    assert node.on_cloud(later) is not None


# -- social force node ----------------------------------------------------------------------


def test_social_force_node_ignores_stale_and_repeated_samples(bus: InProcessBus) -> None:
    received = collect(bus, "/social_force/human")
    node = SocialForceNode(bus, "human", SocialForceParams(window=0.5))
    t = 0.0
    for k in range(5):
        t = k * FRAME
        bus.publish(HAND_TOPIC, encode(hand(t, 0.01 * k)))
    assert len(node.estimator) == 5
    out = decode_social_force(received[-1])
    assert out.agent == "human"
    assert out.t == pytest.approx(t)
    assert out.ellipse is not None
    assert out.ellipse.latest == pytest.approx([0.04, 0.0])
    # Repeats (confidence 0) and stale samples do not feed the estimator ...
    for k in range(5, 30):
        stale = (k - 4) * FRAME >= 0.2
        bus.publish(HAND_TOPIC, encode(hand(k * FRAME, 0.04, 0.0, 0.0, stale)))
    assert len(node.estimator) == 5
    # ... and once the window has passed the last real sample, the force is gone.
    last = decode_social_force(received[-1])
    assert last.t == pytest.approx(29 * FRAME)
    assert last.ellipse is None
    assert len(received) == 30 == node.published


def test_social_force_node_drops_malformed_and_out_of_order_messages(
    bus: InProcessBus, caplog: pytest.LogCaptureFixture
) -> None:
    received = collect(bus, "/social_force/human")
    node = SocialForceNode(bus)
    with caplog.at_level(logging.WARNING):
        bus.publish(HAND_TOPIC, b"\xff garbage")
        bus.publish(HAND_TOPIC, b'{"header": 1}')
        bus.publish(HAND_TOPIC, encode({"point": {"x": 0, "y": 0, "z": 0}}))
        bus.publish(HAND_TOPIC, encode(hand(1.0)))
        bus.publish(HAND_TOPIC, encode(hand(0.9)))  # older: out of order
    assert node.dropped == 4
    assert caplog.text.count("dropped") == 4
    assert len(received) == 1
    for k in range(1, 4):  # still working
        bus.publish(HAND_TOPIC, encode(hand(1.0 + k * FRAME, 0.01 * k)))
    assert decode_social_force(received[-1]).ellipse is not None


def test_social_force_node_restarts_when_the_clock_does(bus: InProcessBus) -> None:
    node = SocialForceNode(bus)
    for k in range(5):
        node.on_hand(hand(100.0 + k * FRAME, 0.01 * k))
    out = node.on_hand(hand(0.0, 0.5))  # a new simulation
    assert out is not None
    assert len(node.estimator) == 1
    assert out.ellipse is None


def test_a_sample_taken_after_its_tick_is_in_that_tick_s_estimate(bus: InProcessBus) -> None:
    """In sim time, /clock and the hand are separate topics: the tick a sample was sent in may
    reach the node first. The estimate at that tick must still include the sample."""
    from cobench.runtime.clock import CLOCK_TOPIC, clock_message

    received = collect(bus, "/social_force/human")
    node = SocialForceNode(bus, sim_time=True)
    for k in range(4):
        bus.publish(CLOCK_TOPIC, clock_message(k * 0.01))
        bus.publish(HAND_TOPIC, encode(hand(k * 0.01, 0.01 * k)))
    bus.publish(CLOCK_TOPIC, clock_message(0.05))  # the tick of the next sample, taken first
    bus.publish(HAND_TOPIC, encode(hand(0.04, 0.04)))
    keys = [(m.t, m.newest) for m in map(decode_social_force, received)]
    assert (0.05, 0.03) in keys  # the tick as first taken ...
    assert keys[-1] == (0.05, 0.04)  # ... and again once its sample came
    last = decode_social_force(received[-1])
    assert last.ellipse is not None
    assert last.ellipse.latest == pytest.approx([0.04, 0.0])
    node.close()


def test_a_repeat_of_the_newest_instant_is_dropped(bus: InProcessBus) -> None:
    """A restarted simulator may send its last tick's sample again: same stamp, dropped, the
    window unchanged."""
    node = SocialForceNode(bus)
    for k in range(4):
        node.on_hand(hand(k * FRAME, 0.01 * k))
    assert node.on_hand(hand(3 * FRAME, 0.03)) is None
    assert (len(node.estimator), node.repeats, node.dropped) == (4, 1, 0)


def test_social_force_node_in_3d(bus: InProcessBus) -> None:
    node = SocialForceNode(bus, "human", dims=3)
    out = None
    for k in range(4):
        out = node.on_hand(hand(k * FRAME, 0.01 * k, 0.005 * k))
    assert out is not None
    assert out.ellipse is not None
    assert len(out.ellipse.center) == 3
    with pytest.raises(ValueError, match="dims"):
        SocialForceNode(bus, dims=4)


def test_frames_to_social_force_in_process(bus: InProcessBus) -> None:
    forces = collect(bus, "/social_force/human")
    tracker_node = HandTrackerNode(bus)
    force_node = SocialForceNode(bus)
    path = sweep(12)
    for cloud in frames(path):
        tracker_node.on_cloud(cloud)
    assert len(forces) == 12 == force_node.published
    out = decode_social_force(forces[-1])
    assert out.ellipse is not None
    truth = path[-1]
    assert truth is not None
    assert out.ellipse.latest == pytest.approx(truth[:2], abs=0.006)
    # The hand moved along +x: the ellipse's long axis is along x.
    major = np.asarray(out.ellipse.rotation)[:, int(np.argmax(out.ellipse.axes))]
    assert abs(major[0]) > 0.95


# -- over Zenoh ---------------------------------------------------------------------------


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def test_frames_to_social_force_over_zenoh_on_loopback() -> None:
    from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    server = ZenohBus(ZenohOptions(listen=(endpoint,)))
    try:
        client = ZenohBus(ZenohOptions(connect=(endpoint,)))
        try:
            force_node = SocialForceNode(server)  # the force publisher in one process ...
            got: list[bytes] = []
            arrived = threading.Event()

            def on_force(payload: bytes) -> None:
                got.append(payload)
                if decode_social_force(payload).ellipse is not None:
                    arrived.set()

            client.subscribe("/social_force/human", on_force)
            tracker_node = HandTrackerNode(client)  # ... and the tracker in another
            clouds = frames(sweep(40))
            deadline = time.monotonic() + 10.0
            k = 0
            while not arrived.wait(0.02):
                assert time.monotonic() < deadline, "no social force came back over Zenoh"
                tracker_node.on_cloud(clouds[min(k, len(clouds) - 1)])
                k += 1
            out = decode_social_force(got[-1])
            assert out.agent == "human"
            assert force_node.dropped == 0
        finally:
            client.close()
    finally:
        server.close()


def test_decode_rejects_an_oversized_payload() -> None:
    with pytest.raises(MessageError, match="exceeds"):
        decode(b" " * 100, HandPosition, max_bytes=10)


def test_a_frame_that_is_not_a_cloud_is_dropped_and_the_node_goes_on() -> None:
    from cobench.perception import HandTracker
    from cobench.runtime import InProcessBus
    from cobench.runtime.nodes import HandTrackerNode

    class NoTime:
        xyz = np.zeros((0, 3), np.float32)
        rgb = np.zeros((0, 3), np.uint8)

    node = HandTrackerNode(InProcessBus(), HandTracker(), frame_source=lambda: None)
    assert node.on_cloud(None) is None  # type: ignore[arg-type]
    assert node.on_cloud(NoTime()) is None  # type: ignore[arg-type]
    assert node.dropped == 2
