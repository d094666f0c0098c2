"""The intent filter (``cobench.planning.intent``): a proper distribution that moves towards
the goal the hand approaches and feels, follows a change of mind, and refuses bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.planning.intent import (
    NO_GOAL,
    GoalEvidence,
    IntentBelief,
    IntentParams,
    brier_score,
    goal_evidence,
    update_belief,
)

GOALS = ("join_bases", "place_top")

evidence_values = st.builds(
    GoalEvidence,
    force=st.floats(0.0, 1.0),
    approach=st.floats(-2.0, 2.0),
)


def run(steps: list[dict[str, GoalEvidence]], dt: float = 0.05) -> IntentBelief:
    belief = IntentBelief.uniform(list(GOALS))
    for evidence in steps:
        belief = update_belief(belief, evidence, dt)
    return belief


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(evidence_values, evidence_values), min_size=1, max_size=30),
    st.floats(0.0, 0.5),
)
def test_the_belief_stays_a_distribution_over_the_goals_and_none(
    steps: list[tuple[GoalEvidence, GoalEvidence]], dt: float
) -> None:
    belief = run([dict(zip(GOALS, pair, strict=True)) for pair in steps], dt)
    assert set(belief.probabilities) == {*GOALS, NO_GOAL}
    assert all(0.0 <= p <= 1.0 for p in belief.probabilities.values())
    assert math.isclose(sum(belief.probabilities.values()), 1.0, rel_tol=1e-9)


@settings(max_examples=100, deadline=None)
@given(st.floats(0.05, 1.0), st.floats(0.05, 2.0), st.integers(1, 40))
def test_approaching_and_pressing_on_a_goal_makes_it_more_likely_than_the_others(
    force: float, approach: float, steps: int
) -> None:
    toward = GoalEvidence(force, approach)
    away = GoalEvidence(0.0, -approach)
    belief = run([{"join_bases": toward, "place_top": away}] * steps)
    assert belief.of("join_bases") > belief.of("place_top")
    assert belief.of("join_bases") > 1 / 3


def test_a_still_hand_far_from_both_goals_believes_in_none() -> None:
    still = GoalEvidence(0.0, 0.0)
    belief = run([{"join_bases": still, "place_top": still}] * 40)
    assert belief.most_likely == NO_GOAL
    assert belief.of("join_bases") == pytest.approx(belief.of("place_top"))


def test_a_change_of_mind_is_followed_within_a_second_or_two() -> None:
    toward = GoalEvidence(0.6, 0.3)
    away = GoalEvidence(0.0, -0.3)
    first = [{"join_bases": toward, "place_top": away}] * 40  # 2 s for one
    then = [{"join_bases": away, "place_top": toward}] * 30  # 1.5 s for the other
    belief = run(first)
    assert belief.of("join_bases") > 0.9
    belief = run(first + then)
    assert belief.most_likely == "place_top"


def test_the_switch_rate_keeps_the_belief_from_certainty() -> None:
    toward = GoalEvidence(1.0, 1.0)
    belief = run([{"join_bases": toward, "place_top": GoalEvidence(0.0, -1.0)}] * 400)
    assert belief.of("place_top") > 0.0
    sure = IntentBelief.uniform(list(GOALS))
    for _ in range(400):
        sure = update_belief(
            sure,
            {"join_bases": toward, "place_top": GoalEvidence(0.0, -1.0)},
            0.05,
            IntentParams(switch_rate=0.0),
        )
    assert sure.of("place_top") < belief.of("place_top")


def test_goals_that_leave_are_dropped_and_new_ones_enter() -> None:
    still = GoalEvidence(0.0, 0.0)
    belief = run([{"join_bases": GoalEvidence(0.8, 0.5), "place_top": still}] * 10)
    taken = update_belief(belief, {"place_top": still}, 0.05)
    assert set(taken.probabilities) == {"place_top", NO_GOAL}
    assert math.isclose(sum(taken.probabilities.values()), 1.0)
    grown = update_belief(taken, {"place_top": still, "rest": still}, 0.05)
    assert 0.0 < grown.of("rest") < 0.5


def test_the_update_returns_its_parts() -> None:
    params = IntentParams(force_gain=8.0, approach_gain=20.0, idle_force=0.2)
    belief = update_belief(
        IntentBelief.uniform(list(GOALS)),
        {"join_bases": GoalEvidence(0.5, 0.1), "place_top": GoalEvidence(0.0, 0.0)},
        0.1,
        params,
    )
    assert belief.log_likelihoods["join_bases"] == pytest.approx(0.1 * (8 * 0.5 + 20 * 0.1))
    assert belief.log_likelihoods["place_top"] == pytest.approx(0.0)
    assert belief.log_likelihoods[NO_GOAL] == pytest.approx(0.1 * 8 * 0.2)


def test_the_approach_is_the_velocity_towards_the_nearest_point() -> None:
    points = np.array([[1.0, 0.0], [0.0, 3.0]])
    assert goal_evidence([0, 0, 0.1], [0.5, 0.2], points, 0.3) == GoalEvidence(0.3, 0.5)
    assert goal_evidence([0, 0], [-0.5, 0.0], points, 0.0).approach == pytest.approx(-0.5)
    assert goal_evidence([1, 0], [0.5, 0.0], points, 0.0).approach == 0.0


def test_the_brier_score_is_zero_when_certain_and_right_and_two_when_certain_and_wrong() -> None:
    right = IntentBelief({"join_bases": 1.0, "place_top": 0.0, NO_GOAL: 0.0})
    assert brier_score(right, "join_bases") == 0.0
    assert brier_score(right, "place_top") == 2.0
    uniform = IntentBelief.uniform(list(GOALS))
    assert brier_score(uniform, NO_GOAL) == pytest.approx(2 / 3)
    with pytest.raises(ValueError, match="not a hypothesis"):
        brier_score(uniform, "rest")


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: IntentParams(force_gain=-1.0), "force_gain"),
        (lambda: IntentParams(switch_rate=math.nan), "switch_rate"),
        (lambda: IntentParams(idle_force=1.0), "idle_force"),
        (lambda: GoalEvidence(1.5, 0.0), "force"),
        (lambda: GoalEvidence(0.5, math.inf), "approach"),
        (lambda: IntentBelief.uniform([NO_GOAL]), "no-goal"),
        (lambda: goal_evidence([0, 0], [0, 0], np.zeros((0, 2)), 0.0), "at least one point"),
        (
            lambda: update_belief(IntentBelief.uniform(list(GOALS)), {}, -0.1),
            "dt must be",
        ),
        (
            lambda: update_belief(
                IntentBelief.uniform(list(GOALS)), {NO_GOAL: GoalEvidence(0, 0)}, 0.1
            ),
            "goals are",
        ),
        (
            lambda: update_belief(IntentBelief.uniform(list(GOALS)), {"a": (0.0, 0.0)}, 0.1),  # type: ignore[dict-item]
            "GoalEvidence",
        ),
    ],
)
def test_bad_input_is_refused_saying_what_was_expected(call: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()  # type: ignore[operator]
