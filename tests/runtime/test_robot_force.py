"""The robot's own social force on ``/social_force/robot``: the episode publisher reads each
arm's TCP as the human's estimator reads a hand, with the episode's parameters. While an arm
moves its ellipse sits on its TCP and lies along its motion; an arm that has not moved, or
has stood still for longer than the window, has none (null). It goes out with every
``/workbench/state`` (25 Hz), the demo's real-time episode publishes and records it, and the
rosbridge gateway bridges it as a string, like the human's force.
"""

from __future__ import annotations

import json
import math
import threading
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from prochelpers import wait_for

from cobench.planning import Mode
from cobench.runtime.bus import InProcessBus
from cobench.runtime.recording.publisher import STATE_PERIOD, EpisodePublisher
from cobench.runtime.recording.replay import iter_topic
from cobench.runtime.recording.topics import (
    EPISODE_TOPICS,
    ROBOT_FORCE_TOPIC,
    WORKBENCH_TOPIC,
    is_lossy,
)
from cobench.runtime.rosbridge.messages import DEFAULT_TOPICS, STRING, find_topic
from cobench.scene import layout
from cobench.sim.workbench import Workbench
from cobench.socialforce import Ellipse, SocialForceField, SocialForceParams

TICK = 0.01
"""s: the episodes' physics tick, after each of which the publisher is called."""

PARAMS = SocialForceParams(min_axis=0.05)
"""The human's parameters in the driven test (a floor that is not the estimator's default, so
an arm's ellipse shows it was given them)."""

REACH = [2.9496, 1.6, -1.0, 1.8, 2.92]
"""A reach of the left arm from its rest pose: shoulder, elbow and wrist only, so its TCP
travels in the vertical plane through the base, along one line of the table (about 45 cm)."""

AXIS_TOLERANCE = math.radians(10.0)
"""How far an ellipse's major axis may turn from the TCP's travel over the window."""

EPISODE_WALL = 120.0
"""Seconds of wall time a short real-time episode may take on a loaded machine."""


class DrivenEpisode:
    """What the publisher reads of an episode (``EpisodeLike``), around a bare workbench whose
    arms the test commands itself: no task, no robot jobs, no human samples."""

    def __init__(self, bench: Workbench, params: SocialForceParams) -> None:
        self.bench = bench
        self.field = SocialForceField(params)
        self.robot = SimpleNamespace(job=lambda arm: None)
        self.config = SimpleNamespace(mode=Mode.PEER, scenario="fig5")
        self.events: list[dict[str, Any]] = []
        self.completed_at: float | None = None
        self.min_separation = math.inf
        self.on_sample: Any = None
        self.last_sample: tuple[float, np.ndarray] | None = None

    def snapshot(self) -> dict[str, Any]:
        return {}


class Inbox:
    """Every message of ``topics`` on ``bus``, parsed, in arrival order, per topic."""

    def __init__(self, bus: InProcessBus, *topics: str) -> None:
        self.lock = threading.Lock()
        self.messages: dict[str, list[dict[str, Any]]] = {topic: [] for topic in topics}
        for topic in topics:
            bus.subscribe(topic, lambda payload, topic=topic: self._add(topic, payload))

    def _add(self, topic: str, payload: bytes) -> None:
        with self.lock:
            self.messages[topic].append(json.loads(payload))

    def of(self, topic: str) -> list[dict[str, Any]]:
        with self.lock:
            return list(self.messages[topic])


def check_message(message: dict[str, Any]) -> dict[str, Ellipse | None]:
    """Assert ``message`` is a ``/social_force/robot`` message; each arm's ellipse (or None)."""
    assert set(message) == {"t", "arms"}
    assert isinstance(message["t"], float)
    assert math.isfinite(message["t"])
    assert list(message["arms"]) == list(layout.ARM_NAMES)
    ellipses = {}
    for arm, data in message["arms"].items():
        ellipse = None if data is None else Ellipse.from_dict(data)
        if ellipse is not None:
            assert ellipse.dims == 2  # the table plane
            assert ellipse.to_dict() == data
        ellipses[arm] = ellipse
    return ellipses


def tcp_xy(state: dict[str, Any], arm: str) -> np.ndarray:
    """The table-plane position of ``arm``'s TCP in a ``/workbench/state`` message."""
    return np.array(state["arms"][arm]["tcp"][:2])


def axis_angle(axis: np.ndarray, direction: np.ndarray) -> float:
    """The angle (rad) between an ellipse's axis (either way along it) and ``direction``."""
    cosine = abs(float(axis @ direction)) / (np.linalg.norm(axis) * np.linalg.norm(direction))
    return math.acos(min(1.0, cosine))


def test_an_arm_s_ellipse_follows_its_tcp_along_its_motion_and_goes_once_it_is_still() -> None:
    bench = Workbench(seed=0)
    episode = DrivenEpisode(bench, PARAMS)
    bus = InProcessBus()
    inbox = Inbox(bus, ROBOT_FORCE_TOPIC, WORKBENCH_TOPIC)
    publisher = EpisodePublisher(episode, bus)
    assert publisher.arm_forces.field.params is episode.field.params
    arm = bench.arm("left_arm")
    ticks = 0

    def play(seconds: float) -> None:
        nonlocal ticks
        for _ in range(round(seconds / TICK)):
            bench.step(TICK)
            ticks += 1
            publisher.publish()

    play(0.5)
    arm.command_joints(REACH, duration=0.5)  # stretched to the joints' speed limits
    moving_from = bench.time
    play(arm.trajectory_duration)
    still_from = bench.time
    play(PARAMS.window + 1.0)  # settled, then still for longer than the window
    publisher.close()
    bus.close()

    forces = inbox.of(ROBOT_FORCE_TOPIC)
    states = {state["t"]: state for state in inbox.of(WORKBENCH_TOPIC)}
    # one with every state, at 25 Hz of simulated time
    assert [m["t"] for m in forces] == sorted(states)
    assert len(forces) == pytest.approx(ticks * TICK / STATE_PERIOD, abs=1)
    times = sorted(states)
    window = round(PARAMS.window / STATE_PERIOD)
    along = 0
    for k, message in enumerate(forces):
        ellipses = check_message(message)
        t, state = message["t"], states[message["t"]]
        assert ellipses["right_arm"] is None  # never moved
        left = ellipses["left_arm"]
        if t <= moving_from:
            assert left is None, t  # not moved yet
        if t > still_from + PARAMS.window + 0.5:
            assert left is None, t  # still for longer than the window (settled within 0.5 s)
        if left is None:
            continue
        assert left.axes.min() >= PARAMS.min_axis - 1e-12  # the human's parameters
        # centred on the newest sample (lead 1): where the TCP is now, or was when it stopped
        assert np.linalg.norm(left.center - tcp_xy(state, "left_arm")) < 0.005, t
        travel = tcp_xy(state, "left_arm") - tcp_xy(states[times[max(0, k - window)]], "left_arm")
        if left.axes[0] > 1.5 * left.axes[1] and np.linalg.norm(travel) > 0.05:
            assert axis_angle(left.rotation[:, 0], travel) < AXIS_TOLERANCE, t
            along += 1
    assert along >= 10  # the reach drew a long ellipse for a good part of it
    assert any(check_message(m)["left_arm"] is not None for m in forces)


def test_a_tick_published_again_adds_no_sample() -> None:
    bench = Workbench(seed=0)
    episode = DrivenEpisode(bench, SocialForceParams())
    bus = InProcessBus()
    publisher = EpisodePublisher(episode, bus)
    bench.arm("left_arm").command_joints(REACH, duration=0.5)
    for _ in range(30):
        bench.step(TICK)
        publisher.publish()
    estimator = publisher.arm_forces.field.estimator("left_arm")
    before = len(estimator)
    for _ in range(5):  # the demo shows its last state again and again once it has ended
        publisher.publish(force=True)
    assert len(estimator) == before
    publisher.close()
    bus.close()


def test_the_topic_is_recorded_lossy_and_bridged_as_a_string() -> None:
    assert ROBOT_FORCE_TOPIC in EPISODE_TOPICS
    assert is_lossy(ROBOT_FORCE_TOPIC)
    spec = find_topic(DEFAULT_TOPICS, ROBOT_FORCE_TOPIC)
    assert spec is not None
    assert spec.type == STRING
    assert not spec.reliable


@pytest.mark.slow
def test_a_real_time_episode_publishes_and_records_each_arm_s_force(tmp_path: Path) -> None:
    from cobench.scenarios.config import ScenarioResult
    from cobench.scenarios.realtime import RealTimeEpisode, RealTimeOptions

    # fig5 at 20 times real time: the robot starts at 1 s and sends one arm off at once
    options = RealTimeOptions(mode="peer", speed=20.0, kinect=False, max_time=3.0)
    bus = InProcessBus()
    inbox = Inbox(bus, ROBOT_FORCE_TOPIC, WORKBENCH_TOPIC)
    results: list[ScenarioResult] = []
    path = tmp_path / "fig5.mcap"
    realtime = RealTimeEpisode(
        options, bus, tmp_path / "tree.taskdb", record=path, on_result=results.append
    )
    try:
        realtime.start()
        wait_for(lambda: bool(results), EPISODE_WALL, "the episode's end")
        assert realtime.error is None
    finally:
        realtime.stop()
        bus.close()
    forces = inbox.of(ROBOT_FORCE_TOPIC)
    states = {state["t"]: state for state in inbox.of(WORKBENCH_TOPIC)}
    assert len(forces) >= results[0].sim_time / STATE_PERIOD - 1
    initial = {arm: tcp_xy(states[min(states)], arm) for arm in layout.ARM_NAMES}
    moved: dict[str, float] = {}  # each arm's first time its TCP left its start
    drawn = set()
    for message in forces:
        ellipses = check_message(message)
        state = states[message["t"]]
        for arm, ellipse in ellipses.items():
            tcp = tcp_xy(state, arm)
            if arm not in moved and np.linalg.norm(tcp - initial[arm]) > 1e-6:
                moved[arm] = message["t"]
            if arm not in moved:
                assert ellipse is None, (arm, message["t"])
            if ellipse is not None:
                drawn.add(arm)
                assert np.linalg.norm(ellipse.center - tcp) < 0.01, (arm, message["t"])
    assert drawn  # an arm went to work
    assert drawn <= set(moved)
    assert set(moved) != set(layout.ARM_NAMES)  # and the other one had not moved yet
    kept = [json.loads(data) for data in iter_topic(path, ROBOT_FORCE_TOPIC)]
    assert kept
    for message in kept:
        check_message(message)
    published = {m["t"]: m for m in forces}
    assert all(published[m["t"]] == m for m in kept)  # what went out (lossy: maybe fewer)


@pytest.mark.parametrize(
    ("t", "tcp"),
    [(math.nan, (0.1, 0.0, 0.2)), (0.2, (math.inf, 0.0, 0.2)), (0.2, (0.1, 0.0))],
)
def test_a_bad_tcp_sample_is_refused_and_changes_nothing(t: float, tcp: tuple[float, ...]) -> None:
    from cobench.runtime.recording.robot_force import ArmForces

    forces = ArmForces(SocialForceParams(), ("left_arm",))
    for k in range(5):
        forces.add("left_arm", 0.04 * k, (0.01 * k, 0.0, 0.2))
    before = forces.ellipses(0.16)
    with pytest.raises(ValueError, match="left_arm"):
        forces.add("left_arm", t, tcp)
    assert forces.ellipses(0.16) == before
    forces.add("left_arm", 0.20, (0.05, 0.0, 0.2))  # it goes on sampling
    assert forces.ellipses(0.20)["left_arm"] is not None
