"""Switching the executive's mode at run time (a robot whose mode follows the person's role):
a switch between student and peer keeps the held role and the step under way; one into or
out of instructor mode stops what the arms were doing, sends them to rest and releases the
role; an unknown mode changes nothing."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from test_executive import Rig, kinds, near, started_on

from cobench.planning import Mode


def test_student_to_peer_keeps_the_step_under_way_and_goes_on_unpointed() -> None:
    rig = Rig("student")
    pointed = rig.force_on("locate_blue")
    started_on(rig, "locate_blue", pointed)
    events = rig.executive.set_mode(Mode.PEER, rig.t, reason="the person works alongside")
    assert kinds(events) == [("mode", None)]
    assert events[-1]["mode"] == "peer"
    assert events[-1]["previous"] == "student"
    assert events[-1]["reason"] == "the person works alongside"
    assert rig.executive.planner.mode is Mode.PEER
    assert rig.executive.executing == "locate_blue"
    # A peer needs no pointing: the held role's next step starts with no force at all.
    rig.run_until("skill_done", "locate_blue", limit=20.0)
    rig.run_until("skill_start", "push_blue", limit=5.0)
    assert rig.owner("join_bases") == "robot"


def test_into_instructor_mode_the_step_is_aborted_the_arm_rests_and_the_role_is_released() -> None:
    rig = Rig("peer")
    started_on(rig, "locate_blue", rig.force_on("pickup_red"))
    events = rig.executive.set_mode("instructor", rig.t)
    assert [e["type"] for e in events] == ["abort", "release", "mode"]
    assert events[0]["node"] == "locate_blue"
    assert rig.owner("join_bases") is None
    work = rig.executive.job("right_arm")
    assert work is not None
    assert work[0].value == "retreat"
    # The instructor then teaches from scratch: the first lesson is claimed and shown.
    lesson = rig.run_until("lesson", limit=5.0)
    assert lesson["node"] == "locate_blue"


def test_out_of_instructor_mode_the_demonstration_stops_and_the_lesson_is_let_go() -> None:
    rig = Rig("instructor", order=["locate_blue", "push_blue"])
    rig.run_until("stage", "locate_blue")
    assert rig.status("locate_blue") == "active"
    events = rig.executive.set_mode(Mode.STUDENT, rig.t)
    assert [e["type"] for e in events] == ["abort", "release", "mode"]
    assert rig.status("locate_blue") == "available"
    assert rig.owner("join_bases") is None
    # A student waits for guidance: no demonstration, no claim without force.
    later = rig.run(5.0)
    assert not [e for e in later if e["type"] in ("stage", "lesson", "claim", "skill_start")]


def test_the_same_mode_again_does_nothing() -> None:
    rig = Rig("peer")
    rig.run(0.5)
    before = list(rig.executive.events)
    assert rig.executive.set_mode(Mode.PEER, rig.t) == []
    assert rig.executive.events == before


@pytest.mark.parametrize("mode", ["teacher", "", None, 3])
def test_an_unknown_mode_is_refused_and_changes_nothing(mode: object) -> None:
    rig = Rig("student")
    rig.run(0.2)
    before = list(rig.executive.events)
    with pytest.raises(ValueError, match="mode must be one of"):
        rig.executive.set_mode(mode, rig.t)  # type: ignore[arg-type]
    assert rig.executive.planner.mode is Mode.STUDENT
    assert rig.executive.events == before


def test_later_ticks_may_not_go_back_before_a_switch() -> None:
    rig = Rig("student")
    rig.run(0.2)
    rig.executive.set_mode(Mode.PEER, rig.t + 1.0)
    with pytest.raises(ValueError, match="go backwards"):
        rig.step()


def both(rig: Rig) -> Callable[[np.ndarray], np.ndarray]:
    """A force of 0.9 on every keyframe of both roles: every role crowded."""
    points = np.concatenate([rig.keyframes(node) for node in rig.plans])
    return near(points)


def test_leaving_peer_mode_lets_go_of_a_stale_hand_stream() -> None:
    rig = Rig("peer")
    rig.run(0.5)
    rig.run(0.5, hand_age=5.0)  # the glove out of view: a peer pauses, deciding nothing
    assert rig.executive._guards.stale
    events = rig.executive.set_mode(Mode.INSTRUCTOR, rig.t)
    assert events[0]["type"] == "fresh"
    later = rig.run(3.0, hand_age=5.0)  # still no hand: an instructor does not pause on it
    assert ("lesson", "locate_blue") in kinds(later)
    assert not any(rig.executive._guards.holding(arm) for arm in ("left_arm", "right_arm"))


def test_a_halt_ends_when_the_peer_becomes_a_student() -> None:
    rig = Rig("peer")
    started_on(rig, "locate_blue", rig.force_on("pickup_red"))
    rig.run_until("halt", force=both(rig), limit=30.0)  # its role done, the next crowded
    held = rig.executive.decision
    assert held is not None
    assert held.action.value == "halt"
    events = rig.executive.set_mode(Mode.STUDENT, rig.t)
    assert [e["type"] for e in events] == ["resume", "mode"]
    assert events[0]["reason"] == "now student mode"
    # a student does not halt: pointed at its held role's next step, it starts it
    role = rig.executive._held_role()
    assert role is not None
    step = next(n for n, plan in rig.plans.items() if plan.role == role)
    rig.run_until("skill_start", step, rig.force_on(step))


def test_lessons_start_again_from_their_first_round_after_a_switch_away() -> None:
    rig = Rig("instructor", order=["locate_blue", "push_blue"])
    rig.run_until("stage", "locate_blue")
    rig.run_until("stage", "locate_blue", limit=15.0)  # a second round
    rig.executive.set_mode(Mode.STUDENT, rig.t)
    rig.run(3.0)
    rig.executive.set_mode(Mode.INSTRUCTOR, rig.t)
    again = rig.run_until("stage", "locate_blue", limit=15.0)
    assert again["round"] == 1
