"""Inverse kinematics: round trips, the table workspace, approach, unreachable and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from cobench.robot import YOUBOT_ARM, tcp_position
from cobench.robot.kinematics import tcp_pose
from cobench.sim.ik import solve_ik

LOWER, UPPER = np.array(YOUBOT_ARM.lower), np.array(YOUBOT_ARM.upper)
CANDLE = np.array(YOUBOT_ARM.candle)


def configurations() -> st.SearchStrategy[np.ndarray]:
    return st.tuples(*(st.floats(j.lower, j.upper) for j in YOUBOT_ARM.joints)).map(np.array)


def assert_within_limits(q: np.ndarray) -> None:
    assert q.shape == (5,)
    assert np.all(q >= LOWER)
    assert np.all(q <= UPPER)


@settings(max_examples=150, deadline=None)
@given(configurations(), configurations())
# a target straight ahead of the base, whose restarts need joint 1 at its lower limit exactly
@example(np.array([5.0193632189000427e-17, 2.7049999999999996, -4.15625, 0.0, 0.0]), np.zeros(5))
def test_round_trip_from_another_start(q_star: np.ndarray, q_start: np.ndarray) -> None:
    target = tcp_position(q_star)
    result = solve_ik(target, q_start)
    assert result.converged
    assert_within_limits(result.q)
    assert np.linalg.norm(tcp_position(result.q) - target) < 0.005
    assert result.position_error == pytest.approx(
        np.linalg.norm(tcp_position(result.q) - target), abs=1e-9
    )


def test_round_trip_from_the_candle_on_many_configurations() -> None:
    rng = np.random.default_rng(3)
    for q_star in rng.uniform(LOWER, UPPER, size=(150, 5)):
        result = solve_ik(tcp_position(q_star), CANDLE)
        assert result.converged, q_star
        assert np.linalg.norm(tcp_position(result.q) - tcp_position(q_star)) <= 1e-3


TABLE = [
    (r * math.cos(phi), r * math.sin(phi), z)
    for r in (0.2, 0.25, 0.3, 0.35)
    for phi in (-0.8, -0.4, 0.0, 0.4, 0.8)
    for z in (0.02, 0.08, 0.15)
]


@pytest.mark.parametrize("target", TABLE)
def test_table_points_in_front_are_reached(target: tuple[float, float, float]) -> None:
    result = solve_ik(target, CANDLE)
    assert result.converged
    assert_within_limits(result.q)
    assert np.linalg.norm(tcp_position(result.q) - target) < 0.005


@pytest.mark.parametrize(
    "target",
    [(x, y, z) for x in (0.2, 0.24, 0.28) for y in (-0.08, 0.0, 0.08) for z in (0.02, 0.05)],
)
def test_top_down_approach_is_met_where_reachable(target: tuple[float, float, float]) -> None:
    result = solve_ik(target, CANDLE, approach=(0, 0, -1))
    assert result.converged
    axis = tcp_pose(result.q)[:3, 2]
    assert result.approach_error == pytest.approx(math.acos(min(1.0, -axis[2])), abs=1e-6)
    assert result.approach_error < math.radians(1)


def test_unreachable_approach_keeps_the_position() -> None:
    # Sideways (across the arm's plane) cannot be met; the position still is.
    target = (0.25, 0.0, 0.1)
    result = solve_ik(target, CANDLE, approach=(0, 1, 0))
    assert result.converged
    assert result.approach_error > math.radians(30)
    assert np.linalg.norm(tcp_position(result.q) - target) <= 1e-3


def test_approach_is_normalised() -> None:
    a = solve_ik((0.25, 0.0, 0.05), CANDLE, approach=(0, 0, -5))
    b = solve_ik((0.25, 0.0, 0.05), CANDLE, approach=(0, 0, -1))
    assert np.array_equal(a.q, b.q)


@pytest.mark.parametrize("target", [(2.0, 0.0, 0.0), (0.0, 0.0, 1.5), (0.3, 0.3, -0.8)])
def test_unreachable_targets_return_the_best_effort(target: tuple[float, float, float]) -> None:
    result = solve_ik(target, CANDLE)
    assert not result.converged
    assert_within_limits(result.q)
    reach = np.linalg.norm(tcp_position(result.q) - target)
    assert result.position_error == pytest.approx(reach, abs=1e-9)
    assert reach < np.linalg.norm(tcp_position(CANDLE) - target)


def test_deterministic() -> None:
    a = solve_ik((0.3, 0.1, 0.05), CANDLE)
    b = solve_ik((0.3, 0.1, 0.05), CANDLE)
    assert np.array_equal(a.q, b.q)
    assert a.iterations == b.iterations


def test_start_outside_limits_is_clipped() -> None:
    start = CANDLE.copy()
    start[2] = 0.5  # above joint 3's upper limit of 0
    result = solve_ik((0.3, 0.0, 0.1), start)
    assert result.converged
    assert_within_limits(result.q)


@pytest.mark.parametrize(
    ("target", "start", "approach", "match"),
    [
        ((np.nan, 0, 0), CANDLE, None, "target_position"),
        ((0.3, 0, np.inf), CANDLE, None, "target_position"),
        ((0.3, 0), CANDLE, None, "target_position"),
        ("abc", CANDLE, None, "target_position"),
        ((0.3, 0, 0.1), CANDLE[:4], None, "q_start"),
        ((0.3, 0, 0.1), [0, 0, np.nan, 0, 0], None, "q_start"),
        ((0.3, 0, 0.1), CANDLE, (0, 0, 0), "approach"),
        ((0.3, 0, 0.1), CANDLE, (0, np.nan, 1), "approach"),
    ],
)
def test_bad_input_raises(target: object, start: object, approach: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        solve_ik(target, start, approach)  # type: ignore[arg-type]


def test_bad_tolerance_and_iterations_raise() -> None:
    with pytest.raises(ValueError, match="tolerance"):
        solve_ik((0.3, 0, 0.1), CANDLE, tolerance=0.0)
    with pytest.raises(ValueError, match="max_iterations"):
        solve_ik((0.3, 0, 0.1), CANDLE, max_iterations=0)
