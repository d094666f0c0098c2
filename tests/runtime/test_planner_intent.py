"""The planner node's intent belief on an in-process bus: in peer mode, hand samples heading
for one role's keyframes make that role the most likely on ``/intent/human``, a still hand far
from every role keeps ``none`` likely, a role the person holds is no hypothesis; in student
mode the hypotheses are the steps that could start now and the one pointed at becomes the
most likely; the instructor publishes nothing.

Samples are sent 50 ms of sample time apart (the belief's period), each once the node has
answered the one before, so every sample gets its belief and the test keeps pace with the node
however loaded the machine is.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from prochelpers import wait_for

from cobench.planning.intent import NO_GOAL
from cobench.runtime import InProcessBus
from cobench.runtime.bus import Bus
from cobench.runtime.codec import encode
from cobench.runtime.nodes.messages import HandPosition, Header, Point, Time
from cobench.runtime.nodes.planner import (
    INTENT_PERIOD,
    LayoutWorld,
    PlannerNode,
    construction_keyframes,
)
from cobench.runtime.recording.topics import DECISION_TOPIC, INTENT_TOPIC
from cobench.runtime.tasktree import TaskStore, TaskTreeClient, TaskTreeManager
from cobench.tasks import load_task, load_task_definition

WAIT = 10.0
"""Seconds any one message may take to come (generous: a loaded machine)."""


class Topic:
    """Every message of one topic, decoded, in arrival order."""

    def __init__(self, bus: Bus, topic: str) -> None:
        self._lock = threading.Lock()
        self._items: list[dict[str, Any]] = []
        bus.subscribe(topic, self._on)

    def _on(self, payload: bytes) -> None:
        with self._lock:
            self._items.append(json.loads(payload))

    @property
    def items(self) -> list[dict[str, Any]]:
        with self._lock:
            return list(self._items)


@pytest.fixture
def tree(tmp_path: Path) -> Iterator[tuple[Bus, TaskTreeClient]]:
    """An in-process bus with the construction task's manager, nothing claimed."""
    bus = InProcessBus()
    store = TaskStore(tmp_path / "intent.db", synchronous="NORMAL")
    manager = TaskTreeManager(load_task_definition("construction"), store, bus).start()
    client = TaskTreeClient(bus)
    try:
        yield bus, client
    finally:
        manager.stop()
        store.close()
        bus.close()


def keyframes() -> dict[str, np.ndarray]:
    """Every skill node's keyframe points (K, 2) with the blocks where the layout puts them."""
    return construction_keyframes(load_task("construction").snapshot())(LayoutWorld().positions)


def hand(t: float, xy: np.ndarray) -> bytes:
    return encode(
        HandPosition(
            Header(Time.from_seconds(t)), Point(float(xy[0]), float(xy[1]), 0.1), 1.0, False
        )
    )


def play(
    bus: Bus, node: PlannerNode, path: list[np.ndarray], start: float = 1.0
) -> list[dict[str, Any]]:
    """Send the hand through ``path``, one sample per belief period from ``start``, each once
    the node has decided on the one before; the beliefs published meanwhile."""
    beliefs = Topic(bus, INTENT_TOPIC)
    decisions = Topic(bus, DECISION_TOPIC)
    wait_for(lambda: node.snapshot is not None, WAIT, "the task tree")
    for k, xy in enumerate(path):
        t = round(start + k * INTENT_PERIOD, 6)
        bus.publish("/hand/position", hand(t, xy), lossy=True)
        wait_for(
            lambda t=t: any(abs(d["t"] - t) < 1e-6 for d in decisions.items),
            WAIT,
            f"the decision on the sample at {t} s",
        )
    last = round(start + (len(path) - 1) * INTENT_PERIOD, 6)
    if node.intent is not None:
        wait_for(
            lambda: any(abs(b["t"] - last) < 1e-6 for b in beliefs.items), WAIT, "the last belief"
        )
    return beliefs.items


def owners(node: PlannerNode) -> dict[str, str | None]:
    """Each role's owner in the node's newest snapshot (empty before the first)."""
    snapshot = node.snapshot
    if snapshot is None:
        return {}
    return {role["id"]: role.get("owner") for role in snapshot["root"]["children"]}


def towards(start: tuple[float, float], goal: np.ndarray, speed: float, samples: int) -> list:
    """Points of a hand moving from ``start`` straight at ``goal`` at ``speed`` m/s."""
    begin = np.array(start)
    heading = (goal - begin) / np.linalg.norm(goal - begin)
    return [begin + heading * speed * INTENT_PERIOD * k for k in range(samples)]


def test_a_hand_heading_for_a_role_makes_it_the_most_likely(
    tree: tuple[Bus, TaskTreeClient],
) -> None:
    bus, _ = tree
    goal = keyframes()["pickup_red"][0]  # place_top's first step: where the red block is
    path = towards((float(goal[0]), -0.5), goal, 0.3, 30)  # from the person's edge, 1.5 s
    assert np.linalg.norm(path[-1] - goal) > 0.05  # heading there, not there yet
    with PlannerNode(bus, "peer", stale_after=5.0) as node:
        beliefs = play(bus, node, path)
    assert len(beliefs) == len(path)  # one per sample: they come 50 ms apart
    assert [b["t"] for b in beliefs] == pytest.approx([1.0 + 0.05 * k for k in range(30)])
    first, last = beliefs[0], beliefs[-1]
    assert first["agent"] == "robot"
    assert list(first["probabilities"]) == ["join_bases", "place_top", NO_GOAL]
    assert first["probabilities"] == pytest.approx(
        {"join_bases": 1 / 3, "place_top": 1 / 3, NO_GOAL: 1 / 3}, abs=1e-4
    )
    assert last["most_likely"] == "place_top"
    assert last["probabilities"]["place_top"] > 0.6
    assert sum(last["probabilities"].values()) == pytest.approx(1.0, abs=1e-3)
    assert node.beliefs == len(path)


def test_a_still_hand_far_from_every_role_keeps_none_likely_and_a_held_role_is_no_goal(
    tree: tuple[Bus, TaskTreeClient],
) -> None:
    bus, client = tree
    client.claim("place_top", "human")  # the person's own role: nothing to infer
    client.claim("join_bases", "robot")  # the robot's own: still a place the person may go
    corner = np.array([-0.9, -0.55])  # the person's far corner, far from every keyframe
    with PlannerNode(bus, "peer", stale_after=5.0) as node:
        wait_for(
            lambda: owners(node) == {"join_bases": "robot", "place_top": "human"},
            WAIT,
            "the claims",
        )
        beliefs = play(bus, node, [corner] * 30)
    assert len(beliefs) == 30
    assert all(list(b["probabilities"]) == ["join_bases", NO_GOAL] for b in beliefs)
    assert all(b["most_likely"] == NO_GOAL for b in beliefs[1:])
    assert beliefs[-1]["probabilities"][NO_GOAL] > 0.8


def test_a_student_believes_in_the_ready_step_the_hand_points_at(
    tree: tuple[Bus, TaskTreeClient],
) -> None:
    bus, client = tree
    goal = keyframes()["locate_blue"][0]  # join_bases' first step: at the blue block
    path = towards((float(goal[0]), -0.5), goal, 0.3, 30)
    with PlannerNode(bus, "student", stale_after=5.0) as node:
        beliefs = play(bus, node, path)
    assert len(beliefs) == len(path)
    # the next step of each role (place_red waits for push_blue: it is no hypothesis yet)
    assert list(beliefs[0]["probabilities"]) == ["locate_blue", "pickup_red", NO_GOAL]
    assert beliefs[-1]["most_likely"] == "locate_blue"
    assert beliefs[-1]["probabilities"]["locate_blue"] > 0.6
    client.claim("join_bases", "human")  # the person takes a role: its steps are not meant
    with PlannerNode(bus, "student", stale_after=5.0) as node:
        wait_for(lambda: owners(node).get("join_bases") == "human", WAIT, "the claim")
        later = play(bus, node, path[:5], start=5.0)
    assert all(list(b["probabilities"]) == ["pickup_red", NO_GOAL] for b in later)


def test_the_instructor_publishes_no_belief(tree: tuple[Bus, TaskTreeClient]) -> None:
    bus, _ = tree
    goal = keyframes()["pickup_red"][0]
    with PlannerNode(bus, "instructor", stale_after=5.0) as node:
        assert node.intent is None
        beliefs = play(bus, node, towards((float(goal[0]), -0.5), goal, 0.3, 10))
    assert beliefs == []  # every sample was decided on, and none made a belief
    assert node.beliefs == 0
