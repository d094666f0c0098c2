"""Peer mode (paper §IV-2): repulsive force, abort on invasion, halt while crowded."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
from planhelpers import AGENT, grid_keyframes, grid_tree, observe, role_force

from cobench.planning import Action, Decision, PlannerParams, RolePlanner
from cobench.tasks import TaskTree

FORCE = st.floats(0.0, 1.0, allow_nan=False)


@settings(max_examples=80, deadline=None)
@given(forces=st.lists(FORCE, min_size=1, max_size=6), seed=st.integers(0, 2**32))
def test_claims_a_least_force_candidate(forces: list[float], seed: int) -> None:
    n = len(forces)
    obs = observe(grid_tree(n), role_force(forces), keyframes=grid_keyframes(n), seed=seed)
    decision = RolePlanner("peer").decide(obs)
    assert decision.action is Action.CLAIM
    assert decision.skill is None
    assert decision.role is not None
    assert forces[int(decision.role[1:])] == min(forces)
    assert decision.scores[decision.role].desirability == -min(forces)


def holding(n: int, owned_by_human: set[int]) -> TaskTree:
    tree = grid_tree(n)
    tree.claim("r0", AGENT)
    for i in owned_by_human:
        tree.claim(f"r{i}", "human")
    return tree


def peer_decision(
    tree: TaskTree, forces: list[float], params: PlannerParams, **kw: object
) -> Decision:
    obs = observe(tree, role_force(forces), keyframes=grid_keyframes(len(forces)), role="r0", **kw)
    return RolePlanner("peer", params).decide(obs)


@settings(max_examples=150, deadline=None)
@given(
    forces=st.lists(FORCE, min_size=1, max_size=6),
    owned=st.sets(st.integers(1, 5)),
    abort=st.floats(0.0, 1.0),
    halt=st.floats(-1.0, 0.0),
    seed=st.integers(0, 2**32),
)
def test_aborts_exactly_when_an_unclaimed_role_beats_the_held_one_by_more_than_the_threshold(
    forces: list[float], owned: set[int], abort: float, halt: float, seed: int
) -> None:
    n = len(forces)
    owned = {i for i in owned if i < n}
    params = PlannerParams(abort_threshold=abort, halt_threshold=halt)
    decision = peer_decision(holding(n, owned), forces, params, executing=True, seed=seed)
    mine = 0.0 - forces[0]
    unclaimed = [i for i in range(1, n) if i not in owned]
    assert sorted(decision.scores) == sorted(["r0", *(f"r{i}" for i in unclaimed)])
    if unclaimed:
        least = min(forces[i] for i in unclaimed)
        margin = (0.0 - least) - mine
        if margin > abort:
            assert decision.action is Action.ABORT
            assert decision.role is not None
            assert forces[int(decision.role[1:])] == least
            assert int(decision.role[1:]) in unclaimed
            return
        assert decision.action is Action.CONTINUE
    elif mine < halt:
        assert decision.action is Action.HALT
    else:
        assert decision.action is Action.CONTINUE
    assert decision.role == "r0"


def test_abort_margin_boundary_does_not_abort() -> None:
    params = PlannerParams(abort_threshold=0.25)
    at = peer_decision(holding(2, set()), [0.5, 0.25], params, executing=True)
    assert at.action is Action.CONTINUE
    assert "not more than abort_threshold 0.250" in at.reason
    over = peer_decision(holding(2, set()), [0.5, 0.2], params, executing=True)
    assert (over.action, over.role) == (Action.ABORT, "r1")
    assert over.thresholds == {"abort_threshold": 0.25, "halt_threshold": -0.5}


def test_halt_and_resume_follow_the_threshold_with_no_role_unclaimed() -> None:
    params = PlannerParams(halt_threshold=-0.5)
    tree = holding(2, {1})
    halted = False
    story = [
        (0.2, Action.CONTINUE),
        (0.5, Action.CONTINUE),  # desirability -0.5 is not below -0.5
        (0.6, Action.HALT),
        (0.9, Action.HALT),  # still crowded: stay halted
        (0.51, Action.HALT),
        (0.5, Action.RESUME),  # back at the threshold
        (0.4, Action.CONTINUE),
        (0.7, Action.HALT),
        (0.0, Action.RESUME),
    ]
    for force, expected in story:
        decision = peer_decision(tree, [force, 0.0], params, executing=not halted, halted=halted)
        assert decision.action is expected, (force, decision.reason)
        assert decision.role == "r0"
        halted = {Action.HALT: True, Action.RESUME: False}.get(decision.action, halted)


@settings(max_examples=60, deadline=None)
@given(forces=st.lists(FORCE, min_size=1, max_size=20), halt=st.floats(-1.0, 0.0))
def test_halted_exactly_while_the_held_role_is_below_the_threshold(
    forces: list[float], halt: float
) -> None:
    params = PlannerParams(halt_threshold=halt)
    tree = holding(2, {1})
    halted = False
    for force in forces:
        decision = peer_decision(tree, [force, 0.0], params, executing=not halted, halted=halted)
        halted = {Action.HALT: True, Action.RESUME: False}.get(decision.action, halted)
        assert decision.action in (Action.HALT, Action.RESUME, Action.CONTINUE)
        assert halted == (0.0 - force < halt)


def test_halted_agent_still_aborts_for_a_freed_role() -> None:
    tree = holding(2, set())
    decision = peer_decision(tree, [0.9, 0.0], PlannerParams(), halted=True)
    assert (decision.action, decision.role) == (Action.ABORT, "r1")


def test_holding_idle_starts_the_next_skill_or_halts_when_crowded() -> None:
    tree = holding(2, {1})
    start = peer_decision(tree, [0.1, 0.0], PlannerParams())
    assert (start.action, start.role, start.skill) == (Action.CLAIM, "r0", "r0s0")
    crowded = peer_decision(tree, [0.9, 0.0], PlannerParams())
    assert (crowded.action, crowded.role) == (Action.HALT, "r0")


def test_no_candidate_waits() -> None:
    tree = grid_tree(2)
    tree.claim("r0", "human")
    tree.claim("r1", "other")
    decision = RolePlanner("peer").decide(observe(tree, keyframes=grid_keyframes(2)))
    assert (decision.action, decision.role) == (Action.WAIT, None)


def test_lookahead_sees_an_invasion_of_a_later_skill() -> None:
    force = role_force([0.9], skill=1)  # the human works where r0's second skill goes
    tree = holding(2, set())
    near = peer_decision(tree, [0.0, 0.0], PlannerParams(), executing=True)
    assert near.action is Action.CONTINUE
    obs = observe(tree, force, keyframes=grid_keyframes(2), role="r0", executing=True)
    assert RolePlanner("peer").decide(obs).action is Action.CONTINUE
    ahead = RolePlanner("peer", PlannerParams(lookahead=2)).decide(obs)
    assert (ahead.action, ahead.role) == (Action.ABORT, "r1")
    assert ahead.scores["r0"].keyframe_forces == ((0.0,), (0.9,))


def _waiting_on_push(owner_of_join: str | None) -> TaskTree:
    """The construction task with the robot holding the top piece, red picked up, and
    ``place_red`` waiting for ``push_blue``; ``join_bases`` held by ``owner_of_join``."""
    from cobench.tasks import load_task

    tree = load_task("construction")
    tree.claim("place_top", AGENT)
    tree.start("pickup_red", AGENT)
    tree.complete("pickup_red", AGENT)
    if owner_of_join is not None:
        tree.claim("join_bases", owner_of_join)
    return tree


CONSTRUCTION_KEYFRAMES = {
    "locate_blue": [[0.23, 0.0]],
    "push_blue": [[0.1, 0.02]],
    "pickup_red": [[-0.38, 0.04]],
    "place_red": [[-0.075, 0.02]],
    "rest": [[0.0, 0.3]],
}


def test_a_peer_blocked_by_an_unclaimed_role_switches_to_do_that_work() -> None:
    obs = observe(_waiting_on_push(None), keyframes=CONSTRUCTION_KEYFRAMES, role="place_top")
    decision = RolePlanner("peer").decide(obs)
    assert (decision.action, decision.role) == (Action.ABORT, "join_bases")
    assert "push_blue" in decision.reason


def test_a_peer_waits_when_someone_else_does_the_work_it_waits_for() -> None:
    obs = observe(_waiting_on_push("human"), keyframes=CONSTRUCTION_KEYFRAMES, role="place_top")
    decision = RolePlanner("peer").decide(obs)
    assert (decision.action, decision.skill) == (Action.WAIT, "place_red")


def test_a_peer_does_not_switch_into_a_crowded_role_it_waits_for() -> None:
    def on_blue(points: object) -> list[float]:
        return [0.9 if x > 0.05 else 0.0 for x, _ in points]  # type: ignore[attr-defined]

    tree = _waiting_on_push(None)
    obs = observe(tree, on_blue, keyframes=CONSTRUCTION_KEYFRAMES, role="place_top")
    decision = RolePlanner("peer").decide(obs)
    assert decision.action is not Action.ABORT
