"""Inverse kinematics asked the same question again (an instructor replays a demonstration's
keyframes round after round): the same answer to the bit, an answer of the caller's own, and
every other question its own search."""

from __future__ import annotations

import numpy as np

from cobench.robot import YOUBOT_ARM, tcp_position
from cobench.sim.ik import IKResult, solve_ik

CANDLE = np.array(YOUBOT_ARM.candle)
START = np.array([j.lower + 0.3 * (j.upper - j.lower) for j in YOUBOT_ARM.joints])
TARGET = tcp_position(np.array([j.lower + 0.6 * (j.upper - j.lower) for j in YOUBOT_ARM.joints]))


def same(a: IKResult, b: IKResult) -> bool:
    """Whether two answers are the same to the bit."""

    def fields(r: IKResult) -> tuple[bytes, float, float, bool, int]:
        return r.q.tobytes(), r.position_error, r.approach_error, r.converged, r.iterations

    return fields(a) == fields(b)


def test_the_same_question_gets_the_same_answer_to_the_bit() -> None:
    first = solve_ik(TARGET, START, (0.0, 0.0, -1.0))
    solve_ik(TARGET + 0.01, CANDLE)  # another question in between
    assert same(solve_ik(TARGET, START, (0.0, 0.0, -1.0)), first)
    # The approach is a direction: scaled, it is the same question.
    assert same(solve_ik(TARGET, START, (0.0, 0.0, -3.0)), first)


def test_an_answer_is_the_callers_to_change() -> None:
    first = solve_ik(TARGET, START)
    kept = first.q.copy()
    first.q[:] = 0.0
    again = solve_ik(TARGET, START)
    assert np.array_equal(again.q, kept)
    assert again.q is not first.q


def test_another_start_target_approach_or_budget_is_searched_for_itself() -> None:
    base = solve_ik(TARGET, START, (0.0, 0.0, -1.0))
    others = [
        solve_ik(TARGET, CANDLE, (0.0, 0.0, -1.0)),
        solve_ik(TARGET + np.array([0.02, 0.0, 0.0]), START, (0.0, 0.0, -1.0)),
        solve_ik(TARGET, START),
        solve_ik(TARGET, START, (0.0, 0.0, -1.0), max_iterations=1),
    ]
    for other in others:
        assert not same(other, base)
    assert others[3].iterations < base.iterations or not others[3].converged
    moved = others[1]
    assert np.linalg.norm(tcp_position(moved.q) - (TARGET + np.array([0.02, 0.0, 0.0]))) < 0.005


def test_a_tolerance_or_budget_of_numpys_kinds_is_searched_as_before() -> None:
    plain = solve_ik(TARGET, START, (0.0, 0.0, -1.0), tolerance=2e-3, max_iterations=50)
    for tolerance, budget in ((np.array(2e-3), 50), (np.float64(2e-3), np.int64(50))):
        answer = solve_ik(
            TARGET,
            START,
            (0.0, 0.0, -1.0),
            tolerance=tolerance,  # type: ignore[arg-type]
            max_iterations=budget,  # type: ignore[arg-type]
        )
        assert answer.q.tobytes() == plain.q.tobytes()
        assert (answer.position_error, answer.iterations) == (
            plain.position_error,
            plain.iterations,
        )
        assert bool(answer.converged) == plain.converged
