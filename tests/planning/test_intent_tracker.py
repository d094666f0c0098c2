"""The intent tracker (``cobench.planning.intent.IntentTracker``): one person's belief followed
over explicit time from hand samples and force, as the robot's planner, the planner node and
the pages' bars share it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.planning.intent import NO_GOAL, IntentTracker, belief_message

GOALS = {"left": np.array([[-0.3, 0.0]]), "right": np.array([[0.3, 0.0]])}


def no_force(points: np.ndarray) -> np.ndarray:
    return np.zeros(len(points))


def reach(tracker: IntentTracker, start: float, end: float, seconds: float = 1.0) -> None:
    """Samples at 30 Hz of a hand moving along x from ``start`` to ``end`` (m)."""
    for k in range(int(seconds * 30) + 1):
        t = k / 30
        x = start + (end - start) * t / seconds
        if tracker.due(t):
            tracker.update(t, (t, np.array([x, 0.2])), GOALS, no_force)


def test_a_hand_moving_towards_a_goal_makes_it_the_most_likely() -> None:
    tracker = IntentTracker()
    reach(tracker, 0.0, 0.25)
    assert tracker.belief is not None
    assert tracker.belief.most_likely == "right"
    assert tracker.belief.of("right") > 0.6


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-0.5, 0.5), min_size=2, max_size=30), st.floats(0.01, 0.2))
def test_the_same_samples_give_the_same_beliefs(xs: list[float], period: float) -> None:
    def beliefs() -> list[dict[str, float]]:
        tracker = IntentTracker(period=period)
        seen = []
        for k, x in enumerate(xs):
            t = 0.04 * k
            belief = tracker.update(t, (t, np.array([x, 0.0])), GOALS, no_force)
            assert belief is not None
            assert sum(belief.probabilities.values()) == pytest.approx(1.0)
            seen.append(dict(belief.probabilities))
        return seen

    assert beliefs() == beliefs()


def test_updates_are_due_once_a_period_has_passed() -> None:
    tracker = IntentTracker(period=0.05)
    assert tracker.due(0.0)
    tracker.update(0.0, None, GOALS, no_force)
    assert tracker.belief is None  # no sample: no belief, but the time moved on
    assert not tracker.due(0.04)
    assert tracker.due(0.05)


def test_a_sample_no_newer_than_the_last_does_not_move_the_hand() -> None:
    moved, repeated = IntentTracker(), IntentTracker()
    for tracker in (moved, repeated):
        tracker.update(0.0, (0.0, np.array([0.0, 0.2])), GOALS, no_force)
        tracker.update(0.05, (0.05, np.array([0.02, 0.2])), GOALS, no_force)
    # an old sample arriving late (a stamp going back) carries no velocity of its own
    repeated.update(0.10, (0.01, np.array([-0.4, 0.2])), GOALS, no_force)
    moved.update(0.10, (0.05, np.array([0.02, 0.2])), GOALS, no_force)
    assert repeated.belief == moved.belief


def test_goals_leave_and_enter_the_belief() -> None:
    tracker = IntentTracker()
    tracker.update(0.0, (0.0, np.array([0.0, 0.0])), GOALS, no_force)
    belief = tracker.update(0.05, (0.05, np.array([0.0, 0.0])), {"left": GOALS["left"]}, no_force)
    assert belief is not None
    assert set(belief.probabilities) == {"left", NO_GOAL}


def test_the_bus_message_names_every_hypothesis_and_the_most_likely() -> None:
    tracker = IntentTracker()
    reach(tracker, 0.0, 0.25)
    assert tracker.belief is not None
    message = belief_message(1.0, "robot", tracker.belief)
    assert message["agent"] == "robot"
    assert list(message["probabilities"]) == ["left", "right", NO_GOAL]
    assert message["most_likely"] == "right"


@pytest.mark.parametrize("period", [0, -1, float("nan"), "0.05"])
def test_a_bad_period_is_refused(period: object) -> None:
    with pytest.raises(ValueError, match="period"):
        IntentTracker(period=period)  # type: ignore[arg-type]


def test_a_bad_time_is_refused_and_changes_nothing() -> None:
    tracker = IntentTracker()
    tracker.update(0.0, (0.0, np.array([0.0, 0.0])), GOALS, no_force)
    before = tracker.belief, tracker.at
    with pytest.raises(ValueError, match="t must be"):
        tracker.update(float("inf"), (0.1, np.array([0.0, 0.0])), GOALS, no_force)
    assert (tracker.belief, tracker.at) == before


@pytest.mark.parametrize(
    "sample",
    [
        (0.1, np.array([np.nan, 0.0])),
        (float("nan"), np.array([0.0, 0.0])),
        (0.1, np.array([0.0])),
        (0.1,),
    ],
)
def test_a_bad_sample_is_refused_and_changes_nothing(sample: object) -> None:
    tracker = IntentTracker()
    tracker.update(0.0, (0.0, np.array([0.0, 0.2])), GOALS, no_force)
    before = tracker.belief, tracker.at
    with pytest.raises(ValueError, match="hand sample"):
        tracker.update(0.05, sample, GOALS, no_force)  # type: ignore[arg-type]
    assert (tracker.belief, tracker.at) == before
    reach(tracker, 0.0, 0.25)  # and it goes on as before
    assert tracker.belief is not None
    assert tracker.belief.most_likely == "right"


def test_a_goal_named_like_the_no_goal_hypothesis_is_refused_and_changes_nothing() -> None:
    tracker = IntentTracker()
    tracker.update(0.0, (0.0, np.array([0.0, 0.2])), GOALS, no_force)
    before = tracker.belief, tracker.at
    with pytest.raises(ValueError, match="none"):
        tracker.update(0.05, (0.05, np.array([0.01, 0.2])), {NO_GOAL: GOALS["left"]}, no_force)
    assert (tracker.belief, tracker.at) == before
