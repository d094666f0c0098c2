"""The cooperative executive on fake arms, the local construction task tree and the shipped
skills, in explicit time: claims and skills (peer, student, instructor), aborting for a freer
role, halting, the speed-and-separation and stale-stream guards, goal confirmation, staged
demonstrations and their trigger, constructor checks and the node plans."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cobench.planning import Action, RolePlanner, read_task_view
from cobench.robot.controller import FakeArmController, JointCommand, StopCommand
from cobench.runtime.executive import (
    ArmReading,
    CooperativeExecutive,
    Event,
    ExecutiveParams,
    GoalCheck,
    NodePlan,
    PlanError,
    Senses,
    Work,
    keyframe_positions,
    plan_nodes,
    zero_force,
)
from cobench.scene import layout
from cobench.skills.executor import staged_demonstration
from cobench.skills.features import feature_arm, retarget
from cobench.skills.library import shipped_library
from cobench.skills.model import Skill
from cobench.tasks import TaskTree, load_task

DT = 0.01
AGENT = "robot"
ARMS = ("left_arm", "right_arm")
ForceFn = Callable[[np.ndarray], np.ndarray]


class Blocks:
    """The blocks where the layout puts them, resting on the table."""

    def object_position(self, name: str) -> np.ndarray:
        spec = layout.block(name)
        return np.array([*spec.position, spec.half_size[2]])


WORLD = Blocks()


@functools.cache
def skills() -> Mapping[str, Skill]:
    library = shipped_library()
    return {name: library.load(name) for name in library.names()}


def seed_solver(point: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """A stand-in IK: the keyframe's taught joints (the logic does not need the real pose)."""
    return seed


def construction_plans(tree: TaskTree | None = None) -> dict[str, NodePlan]:
    tree = load_task("construction") if tree is None else tree
    return plan_nodes(read_task_view(tree.snapshot()), skills())


def near(points: np.ndarray, value: float = 0.9, radius: float = 0.03) -> ForceFn:
    """A force of ``value`` within ``radius`` (m, table plane) of any of ``points``, 0
    elsewhere."""
    centres = np.asarray(points, dtype=np.float64)[:, :2]

    def force(samples: np.ndarray) -> np.ndarray:
        xy = np.asarray(samples, dtype=np.float64)[:, :2]
        gaps = np.linalg.norm(xy[:, None, :] - centres[None, :, :], axis=2)
        return np.where(gaps.min(axis=1) < radius, value, 0.0)

    return force


class Rig:
    """An executive with its tree, fake arms and a clock stepped by ``DT``."""

    def __init__(
        self,
        mode: str,
        *,
        confirm: GoalCheck | None = None,
        order: Sequence[str] | None = None,
        params: ExecutiveParams | None = None,
        tree: TaskTree | None = None,
        seed: int = 0,
        controllers: Mapping[str, FakeArmController] | None = None,
    ) -> None:
        self.tree = load_task("construction") if tree is None else tree
        self.plans = construction_plans(self.tree)
        self.controllers = {arm: FakeArmController(q0=layout.REST_POSE) for arm in ARMS}
        self.controllers.update(controllers or {})
        self.executive = CooperativeExecutive(
            AGENT,
            RolePlanner(mode),
            self.tree,
            self.plans,
            self.controllers,
            WORLD,
            dict.fromkeys(ARMS, seed_solver),
            layout.arm_base_pose,
            {arm: retarget(skills()["rest"], arm) for arm in ARMS},
            confirm=confirm,
            order=order,
            params=params,
            seed=seed,
        )
        self.ticks = 0
        self.events: list[Event] = []

    @property
    def t(self) -> float:
        return self.ticks * DT

    def keyframes(self, node: str) -> np.ndarray:
        return keyframe_positions(self.plans[node], WORLD, layout.arm_base_pose)

    def force_on(self, node: str, value: float = 0.9) -> ForceFn:
        return near(self.keyframes(node), value)

    def step(self, force: ForceFn = zero_force, **senses: Any) -> list[Event]:
        for controller in self.controllers.values():
            controller.advance(DT)
        self.ticks += 1
        events = self.executive.tick(Senses(self.t, force, **senses))
        self.events.extend(events)
        return events

    def run(self, seconds: float, force: ForceFn = zero_force, **senses: Any) -> list[Event]:
        events: list[Event] = []
        for _ in range(round(seconds / DT)):
            events.extend(self.step(force, **senses))
        return events

    def run_until(
        self,
        kind: str,
        node: str | None = None,
        force: ForceFn = zero_force,
        *,
        limit: float = 10.0,
        **senses: Any,
    ) -> Event:
        """Step until an event of ``kind`` (on ``node``) comes; fail after ``limit`` s."""
        for _ in range(round(limit / DT)):
            for event in self.step(force, **senses):
                if event["type"] == kind and (node is None or event["node"] == node):
                    return event
        seen = [(e["type"], e["node"]) for e in self.events]
        raise AssertionError(f"no {kind} event for {node!r} within {limit} s; saw {seen}")

    def owner(self, node: str) -> str | None:
        return self.tree.owner(node)

    def status(self, node: str) -> str:
        return self.tree.status(node).value


def kinds(events: Sequence[Event]) -> list[tuple[str, str | None]]:
    return [(event["type"], event["node"]) for event in events]


def joint_commands(controller: FakeArmController, since: float) -> list[JointCommand]:
    return [c for c in controller.commands if isinstance(c, JointCommand) and c.time >= since]


def stops(controller: FakeArmController, since: float) -> list[StopCommand]:
    return [c for c in controller.commands if isinstance(c, StopCommand) and c.time >= since]


def started_on(rig: Rig, node: str, force: ForceFn, **senses: Any) -> Event:
    """Run until ``node`` starts, then a few ticks so that the arm is under way."""
    event = rig.run_until("skill_start", node, force, **senses)
    rig.run(0.1, force, **senses)
    return event


# -- peer -------------------------------------------------------------------------------------


def test_peer_takes_the_free_role_and_runs_its_skills_in_order() -> None:
    rig = Rig("peer")
    busy = rig.force_on("pickup_red")  # the other agent works at the red block
    claim = rig.run_until("claim", force=busy)
    assert claim["node"] == "join_bases"
    assert claim["agent"] == AGENT
    assert rig.owner("join_bases") == AGENT
    start = rig.run_until("skill_start", force=busy)
    assert (start["node"], start["arm"], start["skill"]) == (
        "locate_blue",
        "right_arm",
        "locate_blue",
    )
    assert rig.executive.executing == "locate_blue"
    assert rig.executive.job("right_arm") == (Work.TASK, "locate_blue")
    assert rig.executive.job("left_arm") is None
    assert joint_commands(rig.controllers["right_arm"], 0.0)
    assert not joint_commands(rig.controllers["left_arm"], 0.0)
    done = rig.run_until("skill_done", force=busy)
    assert (done["node"], done["arm"]) == ("locate_blue", "right_arm")
    assert rig.status("locate_blue") == "done"
    assert rig.executive.done_order == ["locate_blue"]
    nxt = rig.run_until("skill_start", force=busy)
    assert (nxt["node"], nxt["arm"]) == ("push_blue", "right_arm")
    assert rig.status("push_blue") == "active"
    # Every event carries the agent and its time, and times never go backwards.
    times = [event["t"] for event in rig.events]
    assert times == sorted(times)
    assert {event["agent"] for event in rig.events} == {AGENT}


def test_peer_aborts_for_a_freer_role_releasing_before_claiming() -> None:
    rig = Rig("peer")
    started_on(rig, "locate_blue", rig.force_on("pickup_red"))
    right = rig.controllers["right_arm"]
    switch = rig.t
    crowded = rig.force_on("locate_blue")  # the other agent comes to the blue block
    abort = rig.run_until("abort", force=crowded, limit=4 * 0.05)
    assert abort["node"] == "locate_blue"
    assert abort["arm"] == "right_arm"
    after = rig.events[rig.events.index(abort) :]
    assert kinds(after[:3]) == [
        ("abort", "locate_blue"),
        ("release", "join_bases"),
        ("claim", "place_top"),
    ]
    assert stops(right, switch)
    assert rig.owner("join_bases") is None
    assert rig.status("join_bases") == "available"
    assert rig.status("locate_blue") == "available"
    assert rig.owner("place_top") == AGENT
    # It goes on with the new role on the other arm; the right arm goes back to rest.
    start = rig.run_until("skill_start", force=crowded)
    assert (start["node"], start["arm"]) == ("pickup_red", "left_arm")
    assert rig.executive.job("right_arm") == (Work.RETREAT, "locate_blue")
    rig.run_until("rested", "locate_blue", crowded)
    np.testing.assert_allclose(right.joint_positions(), layout.REST_POSE, atol=1e-9)


def test_peer_halts_when_crowded_with_no_free_role_and_resumes_after() -> None:
    tree = load_task("construction")
    tree.claim("place_top", "human")
    rig = Rig("peer", tree=tree)
    started_on(rig, "locate_blue", zero_force)
    right = rig.controllers["right_arm"]
    halt = rig.run_until("halt", force=rig.force_on("locate_blue"), limit=0.2)
    assert halt["node"] == "locate_blue"
    assert stops(right, halt["t"] - DT)
    frozen = right.joint_positions()
    rig.run(0.5, rig.force_on("locate_blue"))
    np.testing.assert_array_equal(right.joint_positions(), frozen)
    assert rig.owner("join_bases") == AGENT  # halting keeps the role
    assert "halt" not in [e["type"] for e in rig.events if e is not halt]  # reported once
    rig.run_until("resume", "locate_blue", zero_force, limit=0.2)
    rig.run_until("skill_done", "locate_blue", zero_force)
    assert rig.status("locate_blue") == "done"


def _held_roles(tree: TaskTree) -> list[str]:
    return [
        role["id"]
        for role in tree.snapshot()["root"]["children"]
        if role["status"] != "done" and role["owner"] == AGENT
    ]


@settings(
    max_examples=12,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    mode=st.sampled_from(["peer", "student"]),
    segments=st.lists(
        st.tuples(
            st.sampled_from([None, "locate_blue", "push_blue", "pickup_red", "place_red"]),
            st.integers(5, 120),  # ticks
        ),
        min_size=1,
        max_size=8,
    ),
)
def test_the_executive_holds_one_role_at_a_time(
    mode: str, segments: list[tuple[str | None, int]]
) -> None:
    rig = Rig(mode)
    claimed: str | None = None
    for node, ticks in segments:
        force = zero_force if node is None else rig.force_on(node)
        for _ in range(ticks):
            for event in rig.step(force):
                if event["type"] == "release":
                    assert event["node"] == claimed, f"released {event['node']}, held {claimed}"
                    claimed = None
                elif event["type"] == "claim":
                    # The previous role is released or finished before another is claimed.
                    assert claimed is None or rig.status(claimed) == "done", (
                        f"claimed {event['node']} while holding {claimed}: {kinds(rig.events)}"
                    )
                    claimed = event["node"]
            assert len(_held_roles(rig.tree)) <= 1, _held_roles(rig.tree)
            if claimed is not None and rig.status(claimed) != "done":
                assert _held_roles(rig.tree) == [claimed]


def test_same_seed_same_senses_same_events() -> None:
    def episode() -> list[Event]:
        rig = Rig("peer", seed=3)
        rig.run(1.0, zero_force)  # ties broken at random, seeded
        rig.run(1.0, rig.force_on("locate_blue"))
        return rig.events

    first = episode()
    assert first
    assert episode() == first


# -- the speed-and-separation guard -------------------------------------------------------


def test_a_hand_inside_the_protective_distance_stops_the_arm_until_it_stays_clear() -> None:
    params = ExecutiveParams()
    rig = Rig("peer", params=params)
    busy = rig.force_on("pickup_red")
    started_on(rig, "locate_blue", busy)
    right = rig.controllers["right_arm"]
    arm_speed = 0.2
    # an arm slower than resume_speed is judged at resume_speed (the speed it may set off at)
    judged = max(arm_speed, params.resume_speed)
    required = params.separation.protective_distance(0.0, judged)
    close = {"right_arm": ArmReading(required / 2, arm_speed)}
    before = right.joint_positions()
    stop = rig.run_until("protective_stop", "locate_blue", busy, limit=DT, arms=close)
    assert stop["arm"] == "right_arm"
    assert stop["separation"] == pytest.approx(required / 2, abs=1e-4)
    assert stop["required"] == pytest.approx(required, abs=1e-4)
    assert stops(right, stop["t"] - DT)
    rig.run(0.5, busy, arms={"right_arm": ArmReading(required / 2, 0.0)})
    held = right.joint_positions()
    rig.run(0.5, busy, arms={"right_arm": ArmReading(required / 2, 0.0)})
    np.testing.assert_array_equal(right.joint_positions(), held)
    assert np.max(np.abs(held - before)) < 0.05  # it stopped where it was
    assert rig.executive.job("right_arm") == (Work.TASK, "locate_blue")  # paused, not aborted
    assert rig.owner("join_bases") == AGENT
    assert [e["type"] for e in rig.events].count("protective_stop") == 1
    # Far again: it waits resume_delay of clear readings, then sets off again.
    far = {"right_arm": ArmReading(1.0, 0.0)}
    clear_from = rig.t + DT
    resume = rig.run_until("protective_resume", "locate_blue", busy, limit=1.0, arms=far)
    assert resume["arm"] == "right_arm"
    waited = resume["t"] - clear_from
    assert params.separation.resume_delay - 1e-9 <= waited <= params.separation.resume_delay + 0.05
    rig.run(0.1, busy, arms=far)
    assert np.max(np.abs(right.joint_positions() - held)) > 0  # moving again
    rig.run_until("skill_done", "locate_blue", busy, arms=far)
    assert rig.status("locate_blue") == "done"


def test_the_other_arm_is_not_stopped_by_a_hand_near_one_arm() -> None:
    params = ExecutiveParams()
    rig = Rig("peer", params=params)
    busy = rig.force_on("pickup_red")
    started_on(rig, "locate_blue", busy)
    near_left = {"left_arm": ArmReading(0.0, 0.0), "right_arm": ArmReading(1.0, 0.2)}
    events = rig.run(0.3, busy, arms=near_left)
    assert "protective_stop" not in [e["type"] for e in events]  # the left arm is idle
    rig.run_until("skill_done", "locate_blue", busy, arms=near_left)


def test_an_arm_whose_readings_stop_coming_stays_stopped() -> None:
    """``Senses.arms``: an arm not listed keeps the monitor's last verdict, so an arm stopped
    by a close hand does not move again just because the readings stopped coming; a far
    reading releases it."""
    params = ExecutiveParams()
    rig = Rig("peer", params=params)
    busy = rig.force_on("pickup_red")
    started_on(rig, "locate_blue", busy)
    close = {"right_arm": ArmReading(0.0, 0.2)}
    rig.run_until("protective_stop", "locate_blue", busy, limit=DT, arms=close)
    for _ in range(round((params.separation.resume_delay + 0.5) / DT)):
        events = rig.step(busy, arms={})
        assert all(e["type"] != "protective_resume" for e in events)
    far = {"right_arm": ArmReading(math.inf, 0.0)}
    rig.run_until(
        "protective_resume",
        "locate_blue",
        busy,
        limit=params.separation.resume_delay + 0.5,
        arms=far,
    )


# -- the stale hand stream ------------------------------------------------------------------


def test_a_stale_hand_stream_pauses_a_peer_and_stops_its_decisions() -> None:
    params = ExecutiveParams()
    stale_age = params.stale_after * 2
    rig = Rig("peer", params=params)
    busy = rig.force_on("pickup_red")
    started_on(rig, "locate_blue", busy)
    right = rig.controllers["right_arm"]
    stale = rig.run_until("stale", force=busy, limit=DT, hand_age=stale_age)
    assert stale["node"] == "locate_blue"
    decisions = rig.executive.decisions
    rig.run(0.1, busy, hand_age=stale_age)
    held = right.joint_positions()
    # Even a hand on its role does not make it abort: it is not deciding.
    events = rig.run(1.0, rig.force_on("locate_blue"), hand_age=stale_age)
    assert rig.executive.decisions == decisions
    assert [e["type"] for e in events] == []
    np.testing.assert_array_equal(right.joint_positions(), held)
    assert stops(right, stale["t"] - DT)
    fresh = rig.run_until("fresh", force=busy, limit=DT, hand_age=0.0)
    assert fresh["node"] == "locate_blue"
    rig.run_until("skill_done", "locate_blue", busy, hand_age=0.0)
    assert rig.executive.decisions > decisions


def test_a_peer_that_never_heard_from_the_hand_claims_nothing() -> None:
    params = ExecutiveParams()
    rig = Rig("peer", params=params)
    events = rig.run(1.0, zero_force, hand_age=float("inf"))
    assert kinds(events) == [("stale", None)]
    assert rig.executive.decisions == 0
    assert rig.owner("join_bases") is None
    assert rig.owner("place_top") is None
    events = rig.step(zero_force, hand_age=0.0)
    assert [e["type"] for e in events][:2] == ["fresh", "claim"]  # deciding at once


def test_a_stale_stream_within_stale_after_is_not_stale() -> None:
    params = ExecutiveParams()
    rig = Rig("peer", params=params)
    events = rig.run(0.5, zero_force, hand_age=params.stale_after * 0.9)
    assert "stale" not in [e["type"] for e in events]
    assert ("claim", "join_bases") in kinds(events) or ("claim", "place_top") in kinds(events)


def test_a_student_ignores_staleness() -> None:
    params = ExecutiveParams()
    rig = Rig("student", params=params)
    point = rig.force_on("pickup_red")
    claim = rig.run_until("claim", force=point, limit=0.5, hand_age=float("inf"))
    assert claim["node"] == "place_top"
    assert "stale" not in [e["type"] for e in rig.events]
    start = rig.run_until("skill_start", force=point, hand_age=float("inf"))
    assert start["node"] == "pickup_red"


# -- goal confirmation ------------------------------------------------------------------------


def test_an_unconfirmed_goal_fails_the_node_and_gives_up_after_max_failures() -> None:
    checked: list[str] = []

    def confirm(node: str) -> bool | None:
        checked.append(node)
        return False if node == "locate_blue" else None

    params = ExecutiveParams(max_failures=2)
    rig = Rig("peer", confirm=confirm, params=params)
    busy = rig.force_on("pickup_red")
    first = rig.run_until("goal_unconfirmed", "locate_blue", busy)
    assert first["arm"] == "right_arm"
    assert checked == ["locate_blue"]
    assert rig.status("locate_blue") == "failed"
    assert rig.owner("join_bases") == AGENT  # one failure: it tries again
    assert "skill_done" not in [e["type"] for e in rig.events]
    assert rig.executive.done_order == []
    give_up = rig.run_until("give_up", "locate_blue", busy)
    assert give_up["failures"] == params.max_failures
    assert [e["type"] for e in rig.events].count("goal_unconfirmed") == params.max_failures
    after = rig.events[rig.events.index(give_up) + 1]
    assert (after["type"], after["node"]) == ("release", "join_bases")
    assert rig.owner("join_bases") is None


@pytest.mark.parametrize("verdict", [True, None])
def test_a_confirmed_or_unchecked_goal_completes_the_node(verdict: bool | None) -> None:
    rig = Rig("peer", confirm=lambda node: verdict)
    done = rig.run_until("skill_done", "locate_blue", rig.force_on("pickup_red"))
    assert done["goal_confirmed"] is verdict
    assert rig.status("locate_blue") == "done"
    assert "goal_unconfirmed" not in [e["type"] for e in rig.events]


# -- student ------------------------------------------------------------------------------------


def test_a_student_waits_without_guidance() -> None:
    rig = Rig("student")
    rig.run(1.0, zero_force)
    assert rig.events == []
    assert rig.executive.decisions >= 1.0 / rig.executive.params.decision_period - 1
    assert rig.executive.decision is not None
    assert rig.executive.decision.action is Action.WAIT
    assert rig.owner("join_bases") is None
    assert rig.owner("place_top") is None


def test_a_student_ignores_a_cue_below_min_force() -> None:
    rig = Rig("student")
    weak = rig.executive.planner.params.min_force / 2
    rig.run(1.0, rig.force_on("pickup_red", weak))
    assert "claim" not in [e["type"] for e in rig.events]


@pytest.mark.parametrize(
    ("pointed", "role", "arm"),
    [("pickup_red", "place_top", "left_arm"), ("locate_blue", "join_bases", "right_arm")],
)
def test_a_student_claims_the_role_whose_next_skill_is_pointed_at(
    pointed: str, role: str, arm: str
) -> None:
    rig = Rig("student")
    cue = rig.force_on(pointed, rig.executive.planner.params.min_force)
    claim = rig.run_until("claim", force=cue, limit=0.2)
    assert claim["node"] == role
    assert rig.owner(role) == AGENT
    start = rig.run_until("skill_start", force=cue, limit=0.5)
    assert (start["node"], start["arm"]) == (pointed, arm)


# -- instructor ---------------------------------------------------------------------------------


def _stage_events(events: Sequence[Event], node: str) -> list[Event]:
    return [e for e in events if e["type"] == "stage" and e["node"] == node]


def test_an_instructor_stages_demonstrations_that_grow_one_keyframe_per_round() -> None:
    order = ["locate_blue", "push_blue"]
    rig = Rig("instructor", order=order)
    first = rig.step()
    assert kinds(first) == [("claim", "join_bases"), ("lesson", "locate_blue")]
    assert first[1]["arm"] == "right_arm"
    assert rig.status("locate_blue") == "active"
    rig.run_until("stage", "locate_blue")
    # Nobody takes locate_blue up: after a turn at rest it is shown again, never completed.
    rig.run(10.0)
    assert rig.status("locate_blue") == "active"
    assert len(_stage_events(rig.events, "locate_blue")) >= 2

    push = rig.plans["push_blue"].skill
    rig2 = instructor_on_push_blue()
    for _ in range(3):
        rig2.run_until("stage", "push_blue", limit=15.0)
    stages = _stage_events(rig2.events, "push_blue")
    assert [s["round"] for s in stages] == [1, 2, 3]
    path = push.path()
    non_goal = [sid for sid in path if not push.is_goal(sid)]
    k1, k2, k3 = non_goal[:3]
    assert [s["keyframes"] for s in stages] == [[k1], [k1, k2, k1], [k1, k2, k3, k2, k1]]
    for stage in stages:
        sequence = stage["keyframes"]
        assert sequence == sequence[::-1]
        assert not any(push.is_goal(sid) for sid in sequence)
        assert sequence == list(staged_demonstration(push, stage["round"]))
        assert stage["arm"] == "right_arm"
    # Each round finishes before the next starts, and the arm really plays it.
    done_rounds = [e["round"] for e in rig2.events if e["type"] == "stage_done"]
    assert done_rounds[:2] == [1, 2]
    assert rig2.status("push_blue") == "active"


def test_the_students_force_at_the_goal_completes_the_lesson_and_moves_on() -> None:
    rig = Rig("instructor", order=["locate_blue", "push_blue"])
    rig.run_until("stage", "locate_blue")
    goal = rig.keyframes("locate_blue")[-1:]
    threshold = rig.executive.planner.params.trigger_threshold
    taken_up = near(goal, threshold, radius=0.01)
    trigger = rig.run_until("trigger", "locate_blue", taken_up, limit=0.2)
    assert trigger["force"] == pytest.approx(threshold)
    after = rig.events[rig.events.index(trigger) + 1]
    assert (after["type"], after["node"]) == ("complete", "locate_blue")
    assert after["rounds"] >= 1
    assert rig.status("locate_blue") == "done"
    lesson = rig.run_until("lesson", force=taken_up, limit=0.2)
    assert lesson["node"] == "push_blue"
    assert rig.status("push_blue") == "active"
    assert rig.owner("join_bases") == AGENT


def instructor_on_push_blue() -> Rig:
    """An instructor whose only lesson is push_blue (locate_blue already done)."""
    tree = load_task("construction")
    tree.claim("join_bases", AGENT)
    tree.start("locate_blue", AGENT)
    tree.complete("locate_blue", AGENT)
    return Rig("instructor", order=["push_blue"], tree=tree)


def test_a_trigger_during_a_round_cuts_it_short_and_sends_the_arm_to_rest() -> None:
    rig = instructor_on_push_blue()
    right = rig.controllers["right_arm"]
    rig.run_until("stage_done", "push_blue", limit=10.0)
    rig.run_until("stage", "push_blue", limit=5.0)  # round 2 under way
    assert rig.executive.job("right_arm") == (Work.DEMO, "push_blue")
    since = rig.t
    goal = near(rig.keyframes("push_blue")[-1:], 0.9, radius=0.01)
    trigger = rig.run_until("trigger", "push_blue", goal, limit=0.2)
    assert rig.status("push_blue") == "done"
    assert stops(right, since)
    assert rig.executive.job("right_arm") == (Work.RETREAT, "push_blue")
    assert "stage_done" not in [e["type"] for e in rig.events[rig.events.index(trigger) :]]
    rig.run_until("rested", "push_blue", zero_force, limit=5.0)
    np.testing.assert_allclose(right.joint_positions(), layout.REST_POSE, atol=1e-9)


def test_a_trigger_between_rounds_also_sends_the_arm_to_rest() -> None:
    """The student took the skill up: the arm gets out of their way, whether or not a round
    was playing at that moment (it was left hovering over the block)."""
    rig = instructor_on_push_blue()
    right = rig.controllers["right_arm"]
    rig.run_until("stage_done", "push_blue", limit=10.0)  # round 1 shown; a pause follows
    assert rig.executive.job("right_arm") is None
    goal = near(rig.keyframes("push_blue")[-1:], 0.9, radius=0.01)
    rig.run_until("trigger", "push_blue", goal, limit=0.2)
    assert rig.status("push_blue") == "done"
    rig.run(5.0)
    assert np.max(np.abs(right.joint_positions() - np.array(layout.REST_POSE))) < 1e-6, (
        f"the arm stayed at {right.end_effector_position().round(3).tolist()}, "
        f"events {kinds(rig.events)}"
    )


def test_a_force_below_the_trigger_away_from_the_goal_does_not_complete() -> None:
    rig = Rig("instructor", order=["locate_blue"])
    rig.run_until("stage", "locate_blue")
    start = rig.keyframes("locate_blue")[:1]  # the first keyframe, 8 cm above the goal in z
    goal_xy = rig.keyframes("locate_blue")[-1, :2]
    # Force only where the goal is not (a spot 5 cm beside it).
    beside = near(np.array([[goal_xy[0] + 0.05, goal_xy[1], 0.0]]), 0.9, radius=0.02)
    rig.run(1.0, beside)
    weak = near(start, rig.executive.planner.params.trigger_threshold / 2, radius=0.05)
    rig.run(1.0, weak)
    assert "trigger" not in [e["type"] for e in rig.events]
    assert rig.status("locate_blue") == "active"


# -- construction and the node plans ---------------------------------------------------------


def test_a_plan_on_an_arm_without_controller_is_refused_naming_it() -> None:
    tree = load_task("construction")
    with pytest.raises(ValueError, match="right_arm"):
        CooperativeExecutive(
            AGENT,
            RolePlanner("peer"),
            tree,
            construction_plans(tree),
            {"left_arm": FakeArmController(q0=layout.REST_POSE)},
            WORLD,
            dict.fromkeys(ARMS, seed_solver),
            layout.arm_base_pose,
            {},
        )


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("decision_period", 0.0),
        ("decision_period", -0.05),
        ("stale_after", float("nan")),
        ("resume_speed", float("inf")),
        ("round_pause", True),
        ("turn_pause", "3"),
        ("speed", 1.5),
        ("speed", 0.0),
        ("max_failures", 0),
        ("max_failures", 1.5),
        ("max_failures", True),  # a bool is not a count (the other fields refuse bools too)
    ],
)
def test_bad_executive_params_are_refused_naming_the_field(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name):
        ExecutiveParams(**{name: value})  # type: ignore[arg-type]


def test_tick_time_must_not_go_backwards() -> None:
    rig = Rig("peer")
    rig.run(0.1)
    events = list(rig.executive.events)
    with pytest.raises(ValueError, match="backwards"):
        rig.executive.tick(Senses(rig.t - DT, zero_force))
    with pytest.raises(ValueError, match="finite"):
        rig.executive.tick(Senses(float("nan"), zero_force))
    assert rig.executive.events == events
    rig.executive.tick(Senses(rig.t, zero_force))  # the same time is fine


def test_plan_nodes_puts_each_role_on_its_taught_arm() -> None:
    plans = construction_plans()
    library = skills()
    assert set(plans) == {
        "locate_blue",
        "push_blue",
        "rest_join",
        "pickup_red",
        "place_red",
        "rest_place",
    }
    arms = {node: plan.arm for node, plan in plans.items()}
    assert arms == {
        "locate_blue": "right_arm",
        "push_blue": "right_arm",
        "rest_join": "right_arm",
        "pickup_red": "left_arm",
        "place_red": "left_arm",
        "rest_place": "left_arm",
    }
    roles = {node: plan.role for node, plan in plans.items()}
    assert roles["rest_join"] == "join_bases"
    assert roles["rest_place"] == "place_top"
    for node, plan in plans.items():
        assert plan.node == node
        assert feature_arm(plan.skill.features) == plan.arm
    # rest was taught on the left arm: the right arm's copy is retargeted, the left one not.
    assert feature_arm(library["rest"].features) == "left_arm"
    assert plans["rest_place"].skill is library["rest"]
    assert plans["rest_join"].skill.features != library["rest"].features
    assert plans["rest_join"].skill.states.keys() == library["rest"].states.keys()


def test_keyframe_positions_follow_the_objects() -> None:
    plans = construction_plans()
    locate = keyframe_positions(plans["locate_blue"], WORLD, layout.arm_base_pose)
    assert locate.shape == (len(plans["locate_blue"].skill.path()), 3)
    blue = layout.block("blue_block").position
    assert np.linalg.norm(locate[-1, :2] - blue) < 0.12

    class Moved(Blocks):
        def object_position(self, name: str) -> np.ndarray:
            return super().object_position(name) + (np.array([0.1, -0.05, 0.0]))

    moved = keyframe_positions(plans["locate_blue"], Moved(), layout.arm_base_pose)
    np.testing.assert_allclose(moved - locate, np.tile([0.1, -0.05, 0.0], (len(locate), 1)))
    # Joint keyframes (rest) are where the arm's forward kinematics puts them: above the base.
    rest = keyframe_positions(plans["rest_join"], WORLD, layout.arm_base_pose)
    base = np.array(layout.arm_base("right_arm"))
    assert np.linalg.norm(rest[0, :2] - base[:2]) < 0.05
    assert rest[0, 2] > 0.2

    class Empty:
        def object_position(self, name: str) -> np.ndarray:
            raise KeyError(name)

    assert keyframe_positions(plans["locate_blue"], Empty(), layout.arm_base_pose).shape == (0, 3)


def test_a_task_naming_a_missing_skill_is_refused_listing_it() -> None:
    tree = load_task("construction")
    library = {name: skill for name, skill in skills().items() if name != "push_blue"}
    with pytest.raises(PlanError, match="push_blue") as error:
        plan_nodes(read_task_view(tree.snapshot()), library)
    assert isinstance(error.value, ValueError)
    assert "locate_blue" not in str(error.value).split("(it has")[0]


# -- found in review ------------------------------------------------------------------------


class Breaking(FakeArmController):
    """A controller whose state reads start failing (a dropped connection)."""

    broken = False

    def is_moving(self) -> bool:
        if self.broken:
            raise ConnectionError("the arm's driver stopped answering")
        return super().is_moving()


def test_a_controller_that_raises_ends_its_job_once_and_is_stopped() -> None:
    broken = Breaking(q0=layout.REST_POSE)
    rig = Rig("peer", controllers={"right_arm": broken})
    busy = rig.force_on("pickup_red")
    started_on(rig, "locate_blue", busy)
    broken.broken = True
    rig.run(1.0, busy)
    fails = [e for e in rig.events if e["type"] == "fail"]
    # each execution fails once and ends; the retry fails too, and then the role is given up
    assert len(fails) == ExecutiveParams().max_failures
    assert all("stopped answering" in e["reason"] for e in fails)
    kinds = [(e["type"], e["node"]) for e in rig.events if e["t"] >= fails[-1]["t"]]
    assert kinds[:3] == [
        ("fail", "locate_blue"),
        ("give_up", "locate_blue"),
        ("release", "join_bases"),
    ]
    assert ("claim", "join_bases") not in kinds, "not claimed again during give_up_pause"
    assert rig.executive.job("right_arm") is None
    roles = [r for r in rig.tree.snapshot()["root"]["children"] if _owner_is_robot(r)]
    assert len(roles) <= 1, "never two roles, even after a broken arm"


def _owner_is_robot(node: Mapping[str, Any]) -> bool:
    if node.get("owner") == AGENT and node["status"] != "done":
        return True
    return any(_owner_is_robot(child) for child in node.get("children", ()))


def test_an_unknown_hand_age_counts_as_stale() -> None:
    rig = Rig("peer")
    events = rig.step(rig.force_on("pickup_red"), hand_age=math.nan)
    assert [e["type"] for e in events] == ["stale"]
    assert events[0]["hand_age"] is None


def test_a_peer_does_not_thrash_between_a_blocked_role_and_the_one_it_waits_for() -> None:
    """Holding the top piece with red picked up, the peer goes to join the bases (what it
    waits for) and stays there, even with some force on the join, instead of switching back
    to a role where it could only wait."""
    rig = Rig("peer")
    rig.tree.claim("place_top", AGENT)
    rig.tree.start("pickup_red", AGENT)
    rig.tree.complete("pickup_red", AGENT)
    some = near(rig.keyframes("locate_blue"), value=0.4)
    rig.run(3.0, some)
    switches = [e for e in rig.events if e["type"] in ("claim", "release")]
    assert [(e["type"], e["node"]) for e in switches] == [
        ("release", "place_top"),
        ("claim", "join_bases"),
    ]
