"""The skill model: validation, the most reinforced path, reinforcement and instructor staging."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.skills.model import (
    Skill,
    SkillError,
    SkillState,
    Transition,
    finger_feature,
    joint_feature,
    reinforce,
    relative_feature,
    staged_keyframes,
    state_id,
    with_states,
)

FEATURES = ("left_arm_joint_1", "left_arm_finger_l")


def state(sid: str, value: float = 0.0) -> SkillState:
    return SkillState(sid, {"left_arm_joint_1": value})


def graph(
    ids: Sequence[str],
    edges: Sequence[tuple[str, str, float]],
    initiate: Sequence[str] = ("a",),
    goals: Sequence[str] = (),
) -> Skill:
    """A skill over ``ids`` with the weighted ``edges``."""
    return Skill(
        name="test",
        features=FEATURES,
        states={sid: state(sid, float(k)) for k, sid in enumerate(ids)},
        transitions=tuple(Transition(s, t, c) for s, t, c in edges),
        initiate_states=tuple(initiate),
        goal_states=tuple(goals),
    )


def chain(n: int, goal: bool = True) -> Skill:
    ids = [f"s{k}" for k in range(n)]
    edges = [(ids[k], ids[k + 1], 1.0) for k in range(n - 1)]
    return graph(ids, edges, initiate=[ids[0]], goals=[ids[-1]] if goal else [])


# --- names and ids ---------------------------------------------------------------------------


def test_feature_names() -> None:
    assert joint_feature("left_arm", 3) == "left_arm_joint_3"
    assert finger_feature("right_arm", "l") == "right_arm_finger_l"
    assert relative_feature("blue_block", "x") == "tcp_from_blue_block_x"


def test_state_id_is_stable_and_depends_on_everything() -> None:
    values = {"b": 1.0, "a": 2.0}
    first = state_id("skill", values)
    assert first == state_id("skill", {"a": 2.0, "b": 1.0})
    assert len(first) == 32
    assert first != state_id("other", values)
    assert first != state_id("skill", {"a": 2.0, "b": 1.5})
    assert first != state_id("skill", values, salt=1)


# --- validation ------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", ["x", None, math.nan, math.inf, True])
def test_state_values_must_be_finite_numbers(bad: object) -> None:
    with pytest.raises(SkillError, match=r"state 's'.*feature 'f'"):
        SkillState("s", {"f": bad})  # type: ignore[dict-item]


@pytest.mark.parametrize("bad", [(1.0, 2.0), (1.0, 2.0, math.nan), ("a", 0.0, 0.0), (1, 2, 3, 4)])
def test_end_effector_must_be_three_finite_numbers(bad: tuple[float, ...]) -> None:
    with pytest.raises(SkillError, match="state 's': end_effector"):
        SkillState("s", {}, bad)  # type: ignore[arg-type]


def test_end_effector_becomes_a_tuple_of_floats() -> None:
    assert SkillState("s", {}, [1, 2, 3]).end_effector == (1.0, 2.0, 3.0)  # type: ignore[arg-type]


def test_state_and_skill_are_immutable_snapshots() -> None:
    values = {"left_arm_joint_1": 1.0}
    s = SkillState("a", values)
    values["left_arm_joint_1"] = 2.0
    assert s.values["left_arm_joint_1"] == 1.0
    with pytest.raises(TypeError):
        s.values["left_arm_joint_1"] = 3.0  # type: ignore[index]
    skill = Skill("k", FEATURES, {"a": s}, initiate_states=["a"])  # type: ignore[arg-type]
    assert skill.initiate_states == ("a",)
    assert skill == Skill("k", FEATURES, {"a": s}, initiate_states=("a",))


def test_skill_needs_a_name() -> None:
    with pytest.raises(SkillError, match="non-empty name"):
        Skill("", FEATURES, {})


def test_features_must_not_repeat() -> None:
    with pytest.raises(SkillError, match="features repeat"):
        Skill("k", ("f", "f"), {})


def test_state_key_must_match_its_id() -> None:
    with pytest.raises(SkillError, match="stored as 'b' has id 'a'"):
        Skill("k", FEATURES, {"b": state("a")})


def test_state_values_must_be_features() -> None:
    with pytest.raises(SkillError, match=r"unknown features \['elbow'\]"):
        Skill("k", FEATURES, {"a": SkillState("a", {"elbow": 1.0})})


@pytest.mark.parametrize("kind", ["initiate_states", "goal_states"])
def test_initiate_and_goal_states_must_exist(kind: str) -> None:
    with pytest.raises(SkillError, match=f"{kind} names missing state 'zz'"):
        Skill("k", FEATURES, {"a": state("a")}, **{kind: ("zz",)})  # type: ignore[arg-type]


def test_transitions_must_join_existing_states() -> None:
    with pytest.raises(SkillError, match="names missing state 'zz'"):
        graph(["a"], [("a", "zz", 1.0)])


@pytest.mark.parametrize("count", [-1.0, math.nan, math.inf, "1"])
def test_transition_counts_must_be_finite_and_non_negative(count: object) -> None:
    with pytest.raises(SkillError, match="'a' -> 'b': count must be a finite number >= 0"):
        graph(["a", "b"], [("a", "b", count)])  # type: ignore[list-item]


def test_lookups() -> None:
    skill = graph(["a", "b"], [("a", "b", 1.0)], goals=["b"])
    assert skill.state("b").id == "b"
    with pytest.raises(KeyError, match="skill 'test' has no state 'c'"):
        skill.state("c")
    assert skill.is_initiate("a")
    assert not skill.is_initiate("b")
    assert skill.is_goal("b")
    assert not skill.is_goal("a")


# --- path ------------------------------------------------------------------------------------


def test_outgoing_is_strongest_first_ties_in_recording_order() -> None:
    skill = graph(["a", "b", "c", "d"], [("a", "b", 1.0), ("a", "c", 3.0), ("a", "d", 1.0)])
    assert [e.target for e in skill.outgoing("a")] == ["c", "b", "d"]


def test_path_follows_the_most_reinforced_branch() -> None:
    ids = ["a", "b", "c", "g"]
    edges = [("a", "b", 1.0), ("a", "c", 4.0), ("b", "g", 1.0), ("c", "g", 1.0)]
    assert graph(ids, edges, goals=["g"]).path() == ("a", "c", "g")
    edges[0] = ("a", "b", 5.0)
    assert graph(ids, edges, goals=["g"]).path() == ("a", "b", "g")


def test_path_maximises_the_product_of_edge_probabilities() -> None:
    # a -> g directly has p = 0.4; a -> b -> g has 0.6 * 0.5 = 0.3.
    ids = ["a", "b", "g", "x"]
    edges = [("a", "b", 3.0), ("a", "g", 2.0), ("b", "g", 1.0), ("b", "x", 1.0)]
    assert graph(ids, edges, goals=["g"]).path() == ("a", "g")


def test_path_ties_go_to_the_state_recorded_first() -> None:
    edges = [("a", "c", 1.0), ("a", "b", 1.0), ("b", "g", 1.0), ("c", "g", 1.0)]
    assert graph(["a", "b", "c", "g"], edges, goals=["g"]).path() == ("a", "b", "g")
    assert graph(["a", "c", "b", "g"], edges, goals=["g"]).path() == ("a", "c", "g")
    for _ in range(3):  # and the same answer every time
        assert graph(["a", "b", "c", "g"], edges, goals=["g"]).path() == ("a", "b", "g")


def test_path_ignores_self_loops_and_zero_counts() -> None:
    edges = [("a", "a", 10.0), ("a", "b", 0.0), ("a", "c", 1.0), ("c", "g", 1.0), ("b", "g", 1.0)]
    assert graph(["a", "b", "c", "g"], edges, goals=["g"]).path() == ("a", "c", "g")


def test_path_without_a_reachable_goal_is_the_longest_strong_chain() -> None:
    assert chain(4, goal=False).path() == ("s0", "s1", "s2", "s3")
    edges = [("a", "b", 1.0), ("b", "c", 1.0), ("x", "g", 1.0)]
    assert graph(["a", "b", "c", "x", "g"], edges, goals=["g"]).path() == ("a", "b", "c")


def test_path_edge_cases() -> None:
    assert graph(["a"], [], initiate=[]).path() == ()
    assert graph(["a"], [], goals=["a"]).path() == ("a",)
    assert graph(["a", "b"], [("a", "b", 1.0)], goals=["a", "b"]).path() == ("a",)


def test_keyframe_positions_follow_the_path() -> None:
    states = {
        "a": SkillState("a", {}, (0.0, 0.0, 0.1)),
        "b": SkillState("b", {}),
        "c": SkillState("c", {}, (0.0, 0.0, 0.3)),
    }
    edges = (Transition("a", "b"), Transition("b", "c"))
    skill = Skill("k", FEATURES, states, edges, ("a",), ("c",))
    assert skill.keyframe_positions() == [(0.0, 0.0, 0.1), (0.0, 0.0, 0.3)]


# --- reinforce and with_states ---------------------------------------------------------------


def test_reinforce_adds_counts_and_new_edges() -> None:
    skill = graph(["a", "b", "c"], [("a", "b", 2.0)])
    stronger = reinforce(skill, ["a", "b", "c"])
    assert [(e.source, e.target, e.count) for e in stronger.transitions] == [
        ("a", "b", 3.0),
        ("b", "c", 1.0),
    ]
    assert skill.transitions[0].count == 2.0  # the original is unchanged
    again = reinforce(stronger, ["a", "b"], amount=2.5)
    assert again.transitions[0].count == 5.5
    assert reinforce(skill, ["a"]) == skill


def test_reinforce_refuses_unknown_states() -> None:
    with pytest.raises(SkillError, match="missing state 'zz'"):
        reinforce(graph(["a"], []), ["a", "zz"])


def test_reinforcing_a_branch_changes_the_path() -> None:
    ids = ["a", "b", "c", "g"]
    edges = [("a", "b", 2.0), ("a", "c", 1.0), ("b", "g", 1.0), ("c", "g", 1.0)]
    skill = graph(ids, edges, goals=["g"])
    assert skill.path() == ("a", "b", "g")
    for _ in range(2):
        skill = reinforce(skill, ["a", "c", "g"])
    assert skill.path() == ("a", "c", "g")


def test_with_states_adds_and_replaces() -> None:
    skill = graph(["a"], [])
    grown = with_states(skill, [state("b", 1.0), state("a", 5.0)])
    assert list(grown.states) == ["a", "b"]
    assert grown.states["a"].values["left_arm_joint_1"] == 5.0


# --- staging ---------------------------------------------------------------------------------


def test_staged_keyframes_on_a_chain() -> None:
    skill = chain(4)
    assert [staged_keyframes(skill, m) for m in range(5)] == [
        (),
        ("s0",),
        ("s0", "s1"),
        ("s0", "s1", "s2"),
        ("s0", "s1", "s2"),
    ]


@pytest.mark.parametrize("bad", [-1, 1.5, True, "2"])
def test_staged_keyframes_needs_a_count(bad: object) -> None:
    with pytest.raises(ValueError, match="repetitions must be an int >= 0"):
        staged_keyframes(chain(3), bad)  # type: ignore[arg-type]


@st.composite
def random_skills(draw: st.DrawFn) -> Skill:
    """A chain with random extra branches, back edges, counts and goal states."""
    n = draw(st.integers(1, 9))
    ids = [f"s{k}" for k in range(n)]
    edges: list[tuple[str, str, float]] = []
    for k in range(n - 1):
        if draw(st.booleans()) or k == 0:
            edges.append((ids[k], ids[k + 1], float(draw(st.integers(1, 5)))))
    extra = draw(
        st.lists(
            st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), st.integers(0, 5)),
            max_size=12,
        )
    )
    edges.extend((ids[a], ids[b], float(c)) for a, b, c in extra)
    goals = draw(st.lists(st.sampled_from(ids), max_size=3, unique=True))
    initiate = draw(st.lists(st.sampled_from(ids), min_size=1, max_size=2, unique=True))
    return graph(ids, edges, initiate=initiate, goals=goals)


@settings(max_examples=200, deadline=None)
@given(random_skills(), st.integers(0, 12))
def test_staged_keyframes_properties(skill: Skill, repetitions: int) -> None:
    staged = staged_keyframes(skill, repetitions)
    route = skill.path()
    playable = [s for s in route if not skill.is_goal(s)]
    assert len(staged) <= repetitions
    assert not any(skill.is_goal(s) for s in staged)
    assert list(staged) == playable[: len(staged)]
    assert len(staged) == min(repetitions, len(playable))
    following = staged_keyframes(skill, repetitions + 1)
    assert following[: len(staged)] == staged
    grows = len(following) == len(staged) + 1
    assert grows or len(staged) == len(playable)


@settings(max_examples=200, deadline=None)
@given(random_skills())
def test_path_is_a_walk_along_positive_edges(skill: Skill) -> None:
    route = skill.path()
    assert route[0] in skill.initiate_states
    assert len(set(route)) == len(route)
    positive = {(e.source, e.target) for e in skill.transitions if e.count > 0}
    assert all((a, b) in positive for a, b in itertools.pairwise(route))
    assert not any(skill.is_goal(s) for s in route[:-1])
    assert route == skill.path()
