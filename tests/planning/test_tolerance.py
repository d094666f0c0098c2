"""Learned tolerance (``cobench.planning.tolerance``): encounters followed reading by reading,
a Beta estimate of how often a person yields, and the peer's thresholds placed by it inside
bounds that never touch the safety monitor."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.planning import PlannerParams
from cobench.planning.tolerance import (
    Encounter,
    Outcome,
    Reading,
    ToleranceEstimate,
    ToleranceParams,
    adapted_thresholds,
    follow_encounter,
)

PARAMS = ToleranceParams()
counts = st.integers(0, 50)


def test_a_first_meeting_plays_with_the_planner_s_defaults() -> None:
    adapted = adapted_thresholds(ToleranceEstimate(), PARAMS)
    assert adapted.p_yield == pytest.approx(0.5)
    assert adapted.planner.abort_threshold == pytest.approx(PlannerParams().abort_threshold)
    assert adapted.planner.halt_threshold == pytest.approx(PlannerParams().halt_threshold)


@settings(max_examples=200, deadline=None)
@given(counts, counts)
def test_thresholds_stay_inside_their_ranges_and_follow_the_person(
    yields: int, pressed: int
) -> None:
    estimate = ToleranceEstimate(yields, pressed)
    adapted = adapted_thresholds(estimate, PARAMS)
    low, high = PARAMS.abort_range
    soon, late = PARAMS.halt_range
    assert low <= adapted.planner.abort_threshold <= high
    assert late <= adapted.planner.halt_threshold <= soon
    more_yields = adapted_thresholds(estimate.after(Outcome.YIELD), PARAMS)
    pressed_on = adapted_thresholds(estimate.after(Outcome.INTRUSION), PARAMS)
    # a yield lets the robot hold on longer; pressing on makes it give way sooner
    assert more_yields.planner.abort_threshold > adapted.planner.abort_threshold
    assert pressed_on.planner.abort_threshold < adapted.planner.abort_threshold
    assert more_yields.planner.halt_threshold < adapted.planner.halt_threshold
    assert pressed_on.planner.halt_threshold > adapted.planner.halt_threshold
    assert estimate.after(Outcome.GAVE_WAY) == estimate.after(Outcome.INTRUSION)


def test_other_planner_parameters_pass_through() -> None:
    base = PlannerParams(min_force=0.4, lookahead=2, aggregation="mean")
    adapted = adapted_thresholds(ToleranceEstimate(3, 0), PARAMS, base).planner
    assert (adapted.min_force, adapted.lookahead, adapted.aggregation) == (0.4, 2, "mean")


Row = tuple[str | None, float | None, bool] | tuple[str | None, float | None, bool, float]


def feed(readings: list[Row]) -> list[Outcome]:
    encounter: Encounter | None = None
    outcomes = []
    for k, row in enumerate(readings):
        held, force, stopped, *left = row
        reading = Reading(0.05 * k, held, force, stopped, left[0] if left else None)
        encounter, outcome = follow_encounter(encounter, reading, PARAMS)
        if outcome is not None:
            outcomes.append(outcome)
    return outcomes


def test_a_person_who_comes_near_and_turns_away_yields() -> None:
    rising = [("place_top", f, False) for f in (0.1, 0.2, 0.35, 0.6, 0.4, 0.2, 0.05, 0.0)]
    assert feed(rising) == [Outcome.YIELD]


def test_a_stop_during_an_encounter_is_one_intrusion_however_long_it_lasts() -> None:
    stopped = [("place_top", 0.5, False), *[("place_top", 0.7, True)] * 20]
    assert feed(stopped) == [Outcome.INTRUSION]
    # it is over once the person's force falls, and a new approach is a new encounter
    again = [
        *stopped,
        ("place_top", 0.05, False),
        ("place_top", 0.5, False),
        ("place_top", 0.0, False),
    ]
    assert feed(again) == [Outcome.INTRUSION, Outcome.YIELD]
    assert feed([("place_top", 0.5, True)]) == [Outcome.INTRUSION], "a stop as they arrive"


def test_the_robot_giving_its_role_up_while_the_person_presses_on_counts_as_pressing() -> None:
    readings = [("place_top", 0.5, False), ("place_top", 0.6, False), ("join_bases", 0.0, False)]
    assert feed(readings) == [Outcome.GAVE_WAY]
    assert feed([("place_top", 0.5, False), (None, None, False)]) == [Outcome.GAVE_WAY]
    # the planner gave way at the very reading the force crossed the approach
    assert feed([("place_top", 0.2, False), ("join_bases", 0.0, False, 0.6)]) == [Outcome.GAVE_WAY]
    assert feed([("place_top", 0.2, False), ("join_bases", 0.0, False, 0.1)]) == []


def test_force_below_the_approach_is_no_encounter_even_with_a_stop() -> None:
    assert (
        feed([("place_top", 0.29, False), ("place_top", 0.2, True), ("place_top", 0.0, False)])
        == []
    )


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"held": "place_top", "force": 1.5}, "force must be"),
        ({"held": "place_top", "force": math.nan}, "force must be"),
        ({"held": "place_top", "force": None}, "held and force come together"),
        ({"held": None, "force": 0.3}, "held and force come together"),
        ({"held": None, "force": None, "left": -0.1}, "left must be"),
        ({"held": None, "force": None, "t": math.inf}, "t must be"),
    ],
)
def test_a_bad_reading_is_refused(fields: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Reading(**{"t": 0.0, **fields})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"approach_force": 0.0}, "approach_force"),
        ({"release_force": 0.3}, "release_force"),
        ({"prior": (0.0, 1.0)}, "prior"),
        ({"abort_range": (0.5, 0.2)}, "abort_range"),
        ({"halt_range": (-0.7, -0.3)}, "halt_range"),
        ({"prior": 1.0}, "prior must be a pair"),
        ({"abort_range": (0.2,)}, "abort_range must be a pair"),
        ({"halt_range": None}, "halt_range must be a pair"),
    ],
)
def test_bad_parameters_are_refused(changes: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ToleranceParams(**changes)  # type: ignore[arg-type]


def test_bad_counts_are_refused() -> None:
    with pytest.raises(ValueError, match="yields"):
        ToleranceEstimate(-1, 0)
    with pytest.raises(ValueError, match="outcome"):
        ToleranceEstimate().after("yield")  # type: ignore[arg-type]
