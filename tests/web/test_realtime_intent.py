"""The demo's real-time episode publishes the robot's belief about where the person heads on
``/intent/human`` in peer mode, records it with the episode, and plays exactly the same episode
with the belief's monitor as without it (the monitor only reads what the robot perceives);
the other modes publish no belief.

Each episode plays at 20 times real time to its end (the fig5 episode completes in about 18 s
of simulated time), so the test waits for the result, never for a fixed time.
"""

from __future__ import annotations

import json
import threading
from itertools import pairwise
from pathlib import Path
from typing import Any

import pytest
from prochelpers import wait_for

from cobench.planning.intent import NO_GOAL
from cobench.runtime.bus import InProcessBus
from cobench.runtime.recording.replay import iter_topic
from cobench.scenarios.config import ScenarioResult
from cobench.scenarios.realtime import INTENT_TOPIC, RealTimeEpisode, RealTimeOptions

pytestmark = pytest.mark.slow

EPISODE_WALL = 120.0
"""Seconds of wall time an episode may take on a loaded machine (it takes a few)."""


def play(
    options: RealTimeOptions, folder: Path, *, monitor: bool = True, record: Path | None = None
) -> tuple[ScenarioResult, list[dict[str, Any]]]:
    """Play one real-time episode to its end on a bus of its own (``monitor=False``: with no
    belief published); its result and the beliefs published while it played."""
    bus = InProcessBus()
    beliefs: list[dict[str, Any]] = []
    lock = threading.Lock()
    results: list[ScenarioResult] = []

    def on_belief(payload: bytes) -> None:
        with lock:
            if not results:  # while it plays: afterwards the last one is published again
                beliefs.append(json.loads(payload))

    bus.subscribe(INTENT_TOPIC, on_belief)

    def on_result(result: ScenarioResult) -> None:
        with lock:
            results.append(result)

    realtime = RealTimeEpisode(
        options, bus, folder / f"tree-{monitor}.taskdb", record=record, on_result=on_result
    )
    if not monitor:
        realtime.intent = None
    try:
        realtime.start()
        wait_for(lambda: bool(results), EPISODE_WALL, "the episode's end")
        assert realtime.error is None
    finally:
        realtime.stop()
        bus.close()
    with lock:
        return results[0], list(beliefs)


def recorded(path: Path, topic: str) -> list[dict[str, Any]]:
    """The JSON messages of ``topic`` in the MCAP file at ``path``, in log time order."""
    return [json.loads(data) for data in iter_topic(path, topic)]


def is_subsequence(part: list[Any], whole: list[Any]) -> bool:
    """Whether ``part`` is ``whole`` with some items left out, the order kept."""
    rest = iter(whole)
    return all(any(item == other for other in rest) for item in part)


def without_repeats(items: list[Any]) -> list[Any]:
    """``items`` without an item equal to the one before it."""
    return [item for k, item in enumerate(items) if k == 0 or item != items[k - 1]]


def test_a_peer_demo_publishes_and_records_the_belief_and_plays_the_same_without_it(
    tmp_path: Path,
) -> None:
    options = RealTimeOptions(mode="peer", speed=20.0, kinect=False)
    path = tmp_path / "peer.mcap"
    watched, beliefs = play(options, tmp_path, record=path)
    plain, none = play(options, tmp_path, monitor=False)
    assert watched.completed
    # the monitor reads, never writes: the same episode, event for event
    assert watched.to_dict() == plain.to_dict()
    assert none == []
    # a belief every 50 ms of simulated time once the robot starts (fig5: at 1 s)
    times = [b["t"] for b in beliefs]
    assert len(beliefs) > 200
    assert times[0] == pytest.approx(1.0, abs=0.011)
    assert all(b - a >= 0.05 - 1e-6 for a, b in pairwise(times))
    assert times[-1] <= watched.sim_time
    for belief in beliefs:
        assert belief["agent"] == "robot"
        probabilities = belief["probabilities"]
        assert list(probabilities)[-1] == NO_GOAL
        assert sum(probabilities.values()) == pytest.approx(1.0, abs=1e-3)
        assert belief["most_likely"] == max(probabilities, key=probabilities.__getitem__)
    # the person claims place_top on the tablet: from then on it is no hypothesis
    claimed = next(e["t"] for e in watched.events if e["type"] == "claim" and e["agent"] == "human")
    for belief in beliefs:
        roles = ["join_bases", "place_top"] if belief["t"] < claimed else ["join_bases"]
        assert list(belief["probabilities"]) == [*roles, NO_GOAL], belief
    assert any(b["t"] < claimed for b in beliefs)
    # recorded with the episode (a lossy stream: the recorder may drop some if it falls
    # behind, the newest first), in order and nothing it was not sent
    kept = recorded(path, INTENT_TOPIC)
    assert kept
    assert is_subsequence(without_repeats(kept), beliefs)


def test_the_instructor_mode_publishes_no_belief(tmp_path: Path) -> None:
    options = RealTimeOptions(mode="instructor", speed=20.0, kinect=False, max_time=3.0)
    result, beliefs = play(options, tmp_path)
    assert result.sim_time == pytest.approx(3.0, abs=0.02)
    assert beliefs == []


def test_a_student_publishes_which_ready_step_the_instructor_points_at(tmp_path: Path) -> None:
    options = RealTimeOptions(mode="student", speed=20.0, kinect=False, max_time=12.0)
    result, beliefs = play(options, tmp_path)
    assert beliefs
    first = next(e for e in result.events if e["type"] == "gesture" and e["agent"] == "human")
    pointed = first["node"]
    # the goals are the steps that could start now; the instructor's first gesture makes its
    # step the most likely before the robot claims the step's role
    claim = next(e for e in result.events if e["type"] == "claim" and e["agent"] == "robot")
    before = [b for b in beliefs if first["t"] <= b["t"] <= claim["t"]]
    assert before
    assert before[-1]["most_likely"] == pointed
