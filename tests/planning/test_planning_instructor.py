"""Instructor mode (paper §IV-3): teach in the preferred order, advance on the trigger."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from planhelpers import AGENT, observe, table_force

from cobench.planning import Action, Decision, PlannerParams, RolePlanner
from cobench.tasks import TaskTree, load_task

KEYFRAMES = {
    "locate_blue": np.array([[0.2, 0.0], [0.25, 0.0]]),
    "push_blue": np.array([[0.25, 0.0], [0.0, 0.0]]),
    "pickup_red": np.array([[-0.4, 0.0], [-0.4, 0.05]]),
    "place_red": np.array([[-0.1, 0.0], [-0.05, 0.0]]),
    "rest": np.array([[0.0, 0.3]]),
}
ORDER = ["locate_blue", "push_blue", "pickup_red", "place_red"]  # the paper's ordering


def goal(skill: str) -> tuple[float, ...]:
    return tuple(KEYFRAMES[skill][-1].tolist())


def finish(tree: TaskTree, *nodes: str, agent: str = "human") -> TaskTree:
    for node in nodes:
        if tree.owner(node) is None:
            tree.claim(node, agent)
        tree.start(node, agent)
        tree.complete(node, agent)
    return tree


def instruct(
    tree: TaskTree, force: dict[tuple[float, ...], float], reading: Any = "max", **kw: Any
) -> Decision:
    kw.setdefault("preferred_order", ORDER)
    obs = observe(tree, table_force(force), keyframes=KEYFRAMES, **kw)
    params = PlannerParams(trigger_threshold=0.5, trigger_reading=reading)
    return RolePlanner("instructor", params).decide(obs)


def test_teaches_the_first_lesson_until_the_student_takes_it_up() -> None:
    tree = load_task("construction")
    teach = instruct(tree, {goal("locate_blue"): 0.49})
    assert (teach.action, teach.role, teach.skill) == (Action.TEACH, "join_bases", "locate_blue")
    assert teach.scores["join_bases"].score == 0.49
    assert teach.thresholds == {"trigger_threshold": 0.5}
    done = instruct(tree, {goal("locate_blue"): 0.5})
    assert (done.action, done.skill) == (Action.COMPLETE, "locate_blue")
    assert "took it up" in done.reason


def test_the_goal_trigger_reads_the_goal_keyframe_only() -> None:
    tree = load_task("construction")
    first = tuple(KEYFRAMES["locate_blue"][0].tolist())
    decision = instruct(tree, {first: 1.0}, reading="goal")
    assert decision.action is Action.TEACH
    assert decision.scores["join_bases"].keyframe_forces == ((1.0, 0.0),)
    assert "at the goal of" in decision.reason


def test_the_default_trigger_reads_the_strongest_force_over_the_lesson() -> None:
    tree = load_task("construction")
    first = tuple(KEYFRAMES["locate_blue"][0].tolist())
    decision = instruct(tree, {first: 0.8})
    assert (decision.action, decision.skill) == (Action.COMPLETE, "locate_blue")
    assert decision.scores["join_bases"].score == 0.8
    assert "at the workspace of" in decision.reason
    weak = instruct(tree, {first: 0.3})
    assert weak.action is Action.TEACH


def test_an_unknown_trigger_reading_is_refused() -> None:
    with pytest.raises(ValueError, match="trigger_reading must be one of"):
        PlannerParams(trigger_reading="somewhere")  # type: ignore[arg-type]


def test_lessons_follow_the_preferred_order_and_skip_done_skills() -> None:
    tree = load_task("construction")
    seen = []
    for _ in range(len(ORDER)):
        decision = instruct(tree, {})
        assert decision.action is Action.TEACH
        seen.append(decision.skill)
        assert decision.skill is not None
        finish(tree, decision.skill)  # the student did it
    assert seen == ORDER
    remaining = instruct(tree, {}, preferred_order=None)
    assert remaining.skill == "rest_join"  # default order: tree order of every skill node
    done = instruct(tree, {})
    assert (done.action, done.role, done.skill) == (Action.WAIT, None, None)
    assert "task complete" in done.reason
    assert done.scores == {}


def test_custom_order() -> None:
    tree = load_task("construction")
    decision = instruct(
        tree, {goal("pickup_red"): 0.8}, preferred_order=["pickup_red", "place_red"]
    )
    assert (decision.action, decision.role, decision.skill) == (
        Action.COMPLETE, "place_top", "pickup_red"
    )  # fmt: skip


def test_a_lesson_without_positions_never_triggers() -> None:
    tree = load_task("construction")
    obs = observe(tree, lambda p: np.ones(len(p)), keyframes={}, preferred_order=ORDER)
    decision = RolePlanner("instructor").decide(obs)
    assert decision.action is Action.TEACH
    assert "no keyframe positions" in decision.reason


@settings(max_examples=60, deadline=None)
@given(force=st.floats(0.0, 1.0), trigger=st.floats(0.01, 1.0))
def test_complete_exactly_at_or_above_the_trigger(force: float, trigger: float) -> None:
    obs = observe(
        load_task("construction"),
        table_force({goal("locate_blue"): force}),
        keyframes=KEYFRAMES,
        preferred_order=ORDER,
    )
    decision = RolePlanner("instructor", PlannerParams(trigger_threshold=trigger)).decide(obs)
    assert decision.action is (Action.COMPLETE if force >= trigger else Action.TEACH)


@pytest.mark.parametrize("role", [None, "place_top"])
def test_what_the_instructor_holds_does_not_change_the_lesson(role: str | None) -> None:
    tree = load_task("construction")
    if role:
        tree.claim(role, AGENT)
    assert instruct(tree, {}, role=role).skill == "locate_blue"
