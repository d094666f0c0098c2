"""Candidates and their scores: which roles count, and the parts behind every score."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from planhelpers import AGENT, grid_keyframes, grid_tree, observe, role_force

from cobench.planning import (
    Mode,
    PlannerParams,
    RolePlanner,
    candidates,
    other_agents_force,
)
from cobench.socialforce import SocialForceField
from cobench.tasks import TaskTree, parse_definition


def smooth_force(points: np.ndarray) -> np.ndarray:
    """A force that differs at every point, so misplaced parts show."""
    return np.exp(-np.sum((points - 0.3) ** 2, axis=1))


positions = hnp.arrays(
    np.float64,
    st.tuples(st.integers(0, 4), st.just(2)),
    elements=st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False),
)


@settings(max_examples=60, deadline=None)
@given(
    layout=st.lists(st.lists(positions, min_size=1, max_size=4), min_size=1, max_size=4),
    done=st.integers(0, 3),
    lookahead=st.integers(1, 4),
    aggregation=st.sampled_from(["max", "mean"]),
    mode=st.sampled_from([Mode.STUDENT, Mode.PEER]),
)
def test_score_parts_are_the_force_at_the_keyframes_of_the_next_skills(
    layout: list[list[np.ndarray]], done: int, lookahead: int, aggregation: str, mode: Mode
) -> None:
    children = [
        {
            "id": f"r{i}",
            "kind": "sequence",
            "children": [
                {"id": f"r{i}s{j}", "kind": "skill", "skill": f"k{i}_{j}"}
                for j in range(len(skills))
            ],
        }
        for i, skills in enumerate(layout)
    ]
    definition = {"name": "t", "root": {"id": "all", "kind": "parallel", "children": children}}
    tree = TaskTree(parse_definition(definition))
    first = layout[0]
    finished = min(done, len(first) - 1)  # keep role r0 unfinished
    if finished:
        tree.claim("r0", AGENT)
        for j in range(finished):
            tree.start(f"r0s{j}", AGENT)
            tree.complete(f"r0s{j}", AGENT)
    keyframes = {
        f"k{i}_{j}": block for i, skills in enumerate(layout) for j, block in enumerate(skills)
    }
    params = PlannerParams(lookahead=lookahead, aggregation=aggregation)  # type: ignore[arg-type]
    role = "r0" if finished else None
    obs = observe(tree, smooth_force, keyframes=keyframes, role=role)
    decision = RolePlanner(mode, params).decide(obs)
    assert list(decision.scores) == [f"r{i}" for i in range(len(layout))]
    for i, skills in enumerate(layout):
        start = finished if i == 0 else 0
        picked = list(range(start, min(start + lookahead, len(skills))))
        score = decision.scores[f"r{i}"]
        assert score.role == f"r{i}"
        assert score.skills == tuple(f"r{i}s{j}" for j in picked)
        expected = [smooth_force(skills[j]) if len(skills[j]) else np.empty(0) for j in picked]
        assert score.keyframe_forces == tuple(tuple(e.tolist()) for e in expected)
        joined = np.concatenate(expected)
        if joined.size == 0:
            assert score.score == 0.0
        elif aggregation == "max":
            assert score.score == joined.max()
        else:
            assert score.score == joined.mean()
        sign = 1.0 if mode is Mode.STUDENT else -1.0
        assert score.desirability == sign * score.score


def test_candidates_exclude_roles_owned_by_others_and_done_roles() -> None:
    tree = grid_tree(5, skills=1)
    tree.claim("r0", "human")
    tree.claim("r1", "human")
    tree.start("r1s0", "human")
    tree.complete("r1s0", "human")
    tree.claim("r2", AGENT)
    tree.claim("r4s0", "human")  # a leaf claimed inside an otherwise unowned role
    obs = observe(tree, keyframes=grid_keyframes(5, skills=1), role="r2")
    assert [role.id for role in candidates(obs)] == ["r2", "r3"]
    for mode in (Mode.STUDENT, Mode.PEER):
        assert list(RolePlanner(mode).decide(obs).scores) == ["r2", "r3"]


def test_a_skill_without_positions_scores_zero() -> None:
    keyframes = grid_keyframes(2, skills=1)
    keyframes["k1_0"] = np.empty((0, 2))
    del keyframes["k0_0"]
    obs = observe(grid_tree(2, skills=1), role_force([0.9, 0.9]), keyframes=keyframes)
    scores = RolePlanner("student").decide(obs).scores
    for role in ("r0", "r1"):
        assert scores[role].score == 0.0
        assert scores[role].keyframe_forces == ((),)


def test_the_force_is_called_once_per_decision_with_every_keyframe() -> None:
    calls: list[np.ndarray] = []

    def force(points: np.ndarray) -> np.ndarray:
        calls.append(points.copy())
        return np.zeros(len(points))

    obs = observe(grid_tree(3), force, keyframes=grid_keyframes(3, per_skill=2))
    RolePlanner("peer", PlannerParams(lookahead=2)).decide(obs)
    assert len(calls) == 1
    assert calls[0].shape == (3 * 2 * 2, 2)
    no_keyframes = observe(grid_tree(3), force)
    RolePlanner("peer").decide(no_keyframes)
    assert len(calls) == 1  # nothing to sample, no call


def test_other_agents_force_excludes_the_deciding_agent() -> None:
    field = SocialForceField()
    t = np.arange(10) / 30.0
    field.extend(AGENT, t, np.stack([0.01 * np.arange(10), np.zeros(10)], axis=1))
    field.extend("human", t, np.stack([1.0 + 0.01 * np.arange(10), np.zeros(10)], axis=1))
    force = other_agents_force(field, AGENT, now=float(t[-1]))
    values = np.asarray(force(np.array([[0.09, 0.0], [1.09, 0.0]])))
    assert values[0] == 0.0
    assert values[1] > 0.9


def test_a_node_s_own_keyframes_take_precedence_over_its_skill_s() -> None:
    """Two nodes may run one skill on different arms (the construction task's two rests):
    positions keyed by node id score that node, the skill's entry scores the others."""
    definition = parse_definition(
        {
            "name": "two_rests",
            "root": {
                "id": "all",
                "kind": "parallel",
                "children": [
                    {
                        "id": "left",
                        "kind": "sequence",
                        "children": [{"id": "rest_left", "kind": "skill", "skill": "rest"}],
                    },
                    {
                        "id": "right",
                        "kind": "sequence",
                        "children": [{"id": "rest_right", "kind": "skill", "skill": "rest"}],
                    },
                ],
            },
        }
    )
    tree = TaskTree(definition)

    def near_right(points: np.ndarray) -> np.ndarray:
        return np.where(np.asarray(points)[:, 0] > 0.5, 0.8, 0.0)

    keyframes = {"rest": [[0.0, 0.0]], "rest_right": [[1.0, 0.0]]}
    scores = RolePlanner("student").decide(observe(tree, near_right, keyframes=keyframes)).scores
    assert scores["right"].score == 0.8
    assert scores["left"].score == 0.0
