"""Student mode (paper §IV-1): attractive force, acting only on a strong enough cue."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from planhelpers import AGENT, grid_keyframes, grid_tree, observe, role_force

from cobench.planning import Action, Observation, PlannerParams, RolePlanner, other_agents_force
from cobench.skills import shipped_library
from cobench.socialforce import SocialForceField
from cobench.tasks import TaskTree, load_task

FORCE = st.floats(0.0, 1.0, allow_nan=False)


@settings(max_examples=80, deadline=None)
@given(
    min_force=st.floats(0.01, 1.0),
    forces=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=6),
    seed=st.integers(0, 2**32),
)
def test_never_acts_when_every_candidate_is_below_min_force(
    min_force: float, forces: list[float], seed: int
) -> None:
    forces = [f * min_force * 0.999 for f in forces]
    n = len(forces)
    obs = observe(grid_tree(n), role_force(forces), keyframes=grid_keyframes(n), seed=seed)
    decision = RolePlanner("student", PlannerParams(min_force=min_force)).decide(obs)
    assert decision.action is Action.WAIT
    assert decision.role is None
    assert "below min_force" in decision.reason


@settings(max_examples=80, deadline=None)
@given(
    min_force=st.floats(0.01, 1.0),
    forces=st.lists(FORCE, min_size=1, max_size=6),
    best=st.integers(0, 5),
    seed=st.integers(0, 2**32),
)
def test_claims_the_strictly_strongest_candidate_at_or_above_min_force(
    min_force: float, forces: list[float], best: int, seed: int
) -> None:
    n = len(forces)
    best %= n
    top = max(min_force, *forces)
    assume(top > 0)
    forces[best] = top
    assume(sum(f == top for f in forces) == 1)
    obs = observe(grid_tree(n), role_force(forces), keyframes=grid_keyframes(n), seed=seed)
    decision = RolePlanner("student", PlannerParams(min_force=min_force)).decide(obs)
    assert decision.action is Action.CLAIM
    assert decision.role == f"r{best}"
    assert decision.skill is None
    assert decision.scores[f"r{best}"].score == top
    assert f"{top:.3f}" in decision.reason


def held_tree(n: int = 2) -> TaskTree:
    tree = grid_tree(n)
    tree.claim("r0", AGENT)
    return tree


def test_holding_and_executing_continues_whatever_the_force() -> None:
    obs = observe(
        held_tree(), role_force([0.0, 1.0]), keyframes=grid_keyframes(2), role="r0", executing=True
    )
    decision = RolePlanner("student").decide(obs)
    assert (decision.action, decision.role, decision.skill) == (Action.CONTINUE, "r0", None)


def test_holding_idle_starts_the_next_skill_when_the_held_role_is_pointed_at() -> None:
    tree = held_tree()
    tree.start("r0s0", AGENT)
    tree.complete("r0s0", AGENT)
    obs = observe(tree, role_force([0.8, 0.3], skill=1), keyframes=grid_keyframes(2), role="r0")
    decision = RolePlanner("student").decide(obs)
    assert (decision.action, decision.role, decision.skill) == (Action.CLAIM, "r0", "r0s1")
    assert decision.scores["r0"].skills == ("r0s1",)


def test_holding_idle_switches_when_another_role_is_pointed_at() -> None:
    obs = observe(held_tree(), role_force([0.1, 0.8]), keyframes=grid_keyframes(2), role="r0")
    decision = RolePlanner("student").decide(obs)
    assert (decision.action, decision.role) == (Action.ABORT, "r1")
    assert "releasing 'r0' to claim 'r1'" in decision.reason


def test_holding_idle_without_a_cue_waits() -> None:
    obs = observe(held_tree(), role_force([0.1, 0.1]), keyframes=grid_keyframes(2), role="r0")
    decision = RolePlanner("student").decide(obs)
    assert (decision.action, decision.role) == (Action.WAIT, "r0")


def test_waits_for_preconditions_of_the_held_roles_next_skill() -> None:
    tree = load_task("construction")
    for op, node in [("claim", "place_top"), ("start", "pickup_red"), ("complete", "pickup_red")]:
        tree.apply(op, node, AGENT)
    keyframes = {"place_red": [[0.0, 0.0]], "push_blue": [[1.0, 1.0]]}
    force = role_force([0.9])  # 0.9 at (0, 0): pointing at place_red's keyframe
    obs = observe(tree, force, keyframes=keyframes, role="place_top")
    decision = RolePlanner("student").decide(obs)
    assert (decision.action, decision.role, decision.skill) == (
        Action.WAIT,
        "place_top",
        "place_red",
    )
    assert "waits for ['push_blue']" in decision.reason


def test_no_candidate_waits() -> None:
    tree = grid_tree(1)
    tree.claim("r0", "human")
    decision = RolePlanner("student").decide(observe(tree, keyframes=grid_keyframes(1)))
    assert decision.action is Action.WAIT
    assert decision.scores == {}
    assert "no role to take" in decision.reason


def test_construction_with_a_real_hand_reaching_for_the_blue_block() -> None:
    """The paper's Fig. 4: the instructor gestures at the blue block; the robot locates it."""
    library = shipped_library()
    keyframes = {
        name: np.asarray(library.load(name).keyframe_positions())[:, :2] for name in library.names()
    }
    field = SocialForceField()
    times = np.arange(12) / 30.0
    target = keyframes["locate_blue"][-1]
    hand = target + np.outer(np.linspace(-0.2, 0.0, 12), (1.0, 0.3))
    field.extend("human", times, hand)
    obs = Observation(
        t=float(times[-1]),
        agent=AGENT,
        snapshot=load_task("construction").snapshot(),
        force=other_agents_force(field, AGENT, now=float(times[-1])),
        keyframes=keyframes,
    )
    decision = RolePlanner("student").decide(obs)
    assert (decision.action, decision.role) == (Action.CLAIM, "join_bases")
    assert decision.scores["join_bases"].score > decision.scores["place_top"].score
