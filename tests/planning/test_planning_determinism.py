"""Purity and seeded tie-breaking: same observation, same decision, to the bit."""

from __future__ import annotations

import doctest
import json
import struct

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from planhelpers import grid_keyframes, grid_tree, observe, role_force, zero_force

import cobench.planning.planner
from cobench.planning import (
    Action,
    Decision,
    Mode,
    Observation,
    PlannerParams,
    RolePlanner,
    decide,
    tie_rng,
)

MODES = [Mode.STUDENT, Mode.PEER, Mode.INSTRUCTOR]


def bits(decision: Decision) -> bytes:
    """Every float of a decision as raw bytes, plus everything else as JSON."""
    floats = [s.score for s in decision.scores.values()]
    floats += [s.desirability for s in decision.scores.values()]
    floats += [f for s in decision.scores.values() for part in s.keyframe_forces for f in part]
    packed = struct.pack(f"{len(floats)}d", *floats)
    return packed + json.dumps(decision.to_dict(), sort_keys=True).encode()


@settings(max_examples=40, deadline=None)
@given(
    forces=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=5),
    seed=st.integers(0, 2**63),
    t=st.floats(0.0, 1e6),
    mode=st.sampled_from(MODES),
)
def test_identical_observations_give_identical_decisions(
    forces: list[float], seed: int, t: float, mode: Mode
) -> None:
    n = len(forces)
    rng = np.random.default_rng(seed % 2**32)
    keyframes = {
        k: v + rng.normal(0, 1e-3, v.shape) for k, v in grid_keyframes(n, per_skill=3).items()
    }

    def make() -> Observation:
        force = role_force(forces)
        return observe(grid_tree(n), force, keyframes=keyframes, seed=seed, t=t)

    planner = RolePlanner(mode, PlannerParams(aggregation="mean"))
    first = planner.decide(make())
    again = planner.decide(make())
    assert first == again
    assert repr(first) == repr(again)
    assert bits(first) == bits(again)
    obs = make()
    assert decide(mode, planner.params, obs) == planner.decide(obs) == planner.decide(obs)


def tied(seed: int, mode: Mode = Mode.PEER, t: float = 1.0) -> str | None:
    obs = observe(
        grid_tree(3), role_force([0.4, 0.4, 0.4]), keyframes=grid_keyframes(3), seed=seed, t=t
    )
    return RolePlanner(mode, PlannerParams(min_force=0.3)).decide(obs).role


def test_ties_are_broken_at_random_across_seeds_and_fixed_per_seed() -> None:
    for mode in (Mode.STUDENT, Mode.PEER):
        picks = [tied(seed, mode) for seed in range(60)]
        assert set(picks) == {"r0", "r1", "r2"}
        assert picks == [tied(seed, mode) for seed in range(60)]
    over_time = {tied(7, t=t / 10) for t in range(60)}
    assert over_time == {"r0", "r1", "r2"}  # the time is part of the seed, too


def test_no_force_is_a_tie_among_all_candidates() -> None:
    picks = set()
    for seed in range(40):
        obs = observe(grid_tree(4), zero_force, keyframes=grid_keyframes(4), seed=seed)
        decision = RolePlanner("peer").decide(obs)
        assert decision.action is Action.CLAIM
        assert "drawn at random among 4 tied" in decision.reason
        picks.add(decision.role)
    assert picks == {"r0", "r1", "r2", "r3"}


def test_only_tied_candidates_are_drawn() -> None:
    for seed in range(30):
        obs = observe(
            grid_tree(3), role_force([0.4, 0.1, 0.4]), keyframes=grid_keyframes(3), seed=seed
        )
        assert RolePlanner("peer").decide(obs).role == "r1"
        assert RolePlanner("student").decide(obs).role in ("r0", "r2")


def test_tie_rng_is_a_function_of_the_observation() -> None:
    def draw(**kw: object) -> int:
        return int(tie_rng(observe(grid_tree(2), **kw)).integers(2**62))

    assert draw(seed=3) == draw(seed=3)
    assert draw(seed=3) != draw(seed=4)
    assert draw(seed=3, agent="a") != draw(seed=3, agent="b")
    assert draw(t=-5.0) == draw(t=-5.0)  # negative times are fine


def test_decision_is_json_able() -> None:
    obs = observe(grid_tree(2), role_force([0.1, 0.6]), keyframes=grid_keyframes(2))
    data = RolePlanner("student").decide(obs).to_dict()
    assert json.loads(json.dumps(data)) == data
    assert data["action"] == "claim"
    assert data["thresholds"] == {"min_force": 0.2}
    assert data["scores"]["r1"]["keyframe_forces"] == [[0.6]]


def test_doctests() -> None:
    failed, _ = doctest.testmod(cobench.planning.planner, raise_on_error=False)
    assert failed == 0
