"""Keyframe skills as state graphs (paper §III-C, docs/design.md §4). Pure: no simulator, no disk.

A skill's states are keyframes: values over a feature list chosen before training (joint
angles, finger openings, or the tool centre point relative to an object), plus the end
effector's position. Transitions between states carry counts that demonstrations along them
reinforce (:func:`reinforce`), and the played path follows the strongest. States and
transitions also count the confirmed executions that went through them (``visits``,
:mod:`cobench.skills.visits`): a record that never changes a state's values or the path a
skill plays. A skill is immutable; training and merging return new ones.
"""

from __future__ import annotations

import hashlib
import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any


class SkillError(ValueError):
    """A skill is malformed: the message names the skill and the offending part."""


def is_visit_count(value: object) -> bool:
    """Whether ``value`` can be a visit count or a revision: a whole number >= 0 (an ``int``,
    not a ``bool``)."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def joint_feature(arm: str, k: int) -> str:
    """Feature name of joint ``k`` (1..5) of ``arm``: ``left_arm_joint_3``."""
    return f"{arm}_joint_{k}"


def finger_feature(arm: str, side: str) -> str:
    """Feature name of a finger (``l`` or ``r``) of ``arm``: ``left_arm_finger_l``."""
    return f"{arm}_finger_{side}"


def relative_feature(obj: str, axis: str) -> str:
    """Feature name of the TCP's offset from ``obj`` along a world axis.

    For example ``tcp_from_blue_block_x``: TCP x minus the block centre's x, in metres.
    """
    return f"tcp_from_{obj}_{axis}"


@dataclass(frozen=True, slots=True)
class Transition:
    """An edge ``source → target`` reinforced ``count`` times (the lab's ``Frequency``)."""

    source: str
    target: str
    count: float = 1.0
    action: str = "SAFESEARCH"
    """The lab's exploration function name; ours is linear interpolation (``SAFESEARCH``)."""
    visits: int = 0
    """Confirmed executions that took this edge (never read by :meth:`Skill.path`)."""


@dataclass(frozen=True, slots=True)
class SkillState:
    """A keyframe: feature values, the end effector position (m, world; None if unknown)."""

    id: str
    values: Mapping[str, float]
    end_effector: tuple[float, float, float] | None = None
    extras: Mapping[str, Any] = field(default_factory=dict)
    """Fields of other formats kept for a lossless round trip (e.g. the lab's RewardLayers)."""
    visits: int = 0
    """Confirmed executions that went through this keyframe."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "values", MappingProxyType(dict(self.values)))
        object.__setattr__(self, "extras", MappingProxyType(dict(self.extras)))
        if not is_visit_count(self.visits):
            raise SkillError(
                f"state {self.id!r}: visits must be a whole number >= 0, got {self.visits!r}"
            )
        if self.end_effector is not None:
            position = tuple(self.end_effector)
            if len(position) != 3 or not all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                for x in position
            ):
                raise SkillError(
                    f"state {self.id!r}: end_effector must be None or 3 finite numbers (m), "
                    f"got {self.end_effector!r}"
                )
            object.__setattr__(self, "end_effector", tuple(float(x) for x in position))
        for name, value in self.values.items():
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise SkillError(f"state {self.id!r}: feature {name!r} is not a number: {value!r}")
            if not math.isfinite(value):
                raise SkillError(f"state {self.id!r}: feature {name!r} is not finite: {value!r}")


_SEQUENCES = (
    "features",
    "transitions",
    "initiate_states",
    "goal_states",
    "preconditions",
    "postconditions",
)


@dataclass(frozen=True, slots=True)
class Skill:
    """A keyframe skill.

    Attributes:
        name: the skill's name (the task tree's skill nodes refer to it).
        features: the features tracked, in order, chosen before training.
        states: state id → keyframe, in the order they were recorded.
        transitions: every edge, in recording order.
        initiate_states, goal_states: ids where executions start and end.
        preconditions, postconditions: predicates (names with arguments) that must hold
            before and hold after; free-form JSON values.
        reference: the object object-relative features are measured from, if any.
        extras: fields of other formats kept for a lossless round trip.
        revision: how many times the stored skill was reinforced by confirmed executions
            (:meth:`cobench.skills.library.SkillLibrary.reinforce` adds one per write).
    """

    name: str
    features: tuple[str, ...]
    states: Mapping[str, SkillState]
    transitions: tuple[Transition, ...] = ()
    initiate_states: tuple[str, ...] = ()
    goal_states: tuple[str, ...] = ()
    preconditions: tuple[Any, ...] = ()
    postconditions: tuple[Any, ...] = ()
    reference: str | None = None
    extras: Mapping[str, Any] = field(default_factory=dict)
    revision: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "states", MappingProxyType(dict(self.states)))
        object.__setattr__(self, "extras", MappingProxyType(dict(self.extras)))
        for name in _SEQUENCES:
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if not self.name or not isinstance(self.name, str):
            raise SkillError(f"a skill needs a non-empty name, got {self.name!r}")
        if not is_visit_count(self.revision):
            raise SkillError(
                f"skill {self.name!r}: revision must be a whole number >= 0, got {self.revision!r}"
            )
        if len(set(self.features)) != len(self.features):
            raise SkillError(f"skill {self.name!r}: features repeat: {list(self.features)}")
        for sid, state in self.states.items():
            if sid != state.id:
                raise SkillError(
                    f"skill {self.name!r}: state stored as {sid!r} has id {state.id!r}"
                )
            unknown = set(state.values) - set(self.features)
            if unknown:
                raise SkillError(
                    f"skill {self.name!r}: state {sid!r} has values for unknown features "
                    f"{sorted(unknown)} (features: {list(self.features)})"
                )
        for kind in ("initiate_states", "goal_states"):
            for sid in getattr(self, kind):
                if sid not in self.states:
                    raise SkillError(f"skill {self.name!r}: {kind} names missing state {sid!r}")
        for edge in self.transitions:
            for end in (edge.source, edge.target):
                if end not in self.states:
                    raise SkillError(
                        f"skill {self.name!r}: transition {edge.source!r} -> {edge.target!r} "
                        f"names missing state {end!r}"
                    )
            count = edge.count
            if not (
                isinstance(count, int | float)
                and not isinstance(count, bool)
                and math.isfinite(count)
                and count >= 0
            ):
                raise SkillError(
                    f"skill {self.name!r}: transition {edge.source!r} -> {edge.target!r}: count "
                    f"must be a finite number >= 0, got {count!r}"
                )
            if not is_visit_count(edge.visits):
                raise SkillError(
                    f"skill {self.name!r}: transition {edge.source!r} -> {edge.target!r}: "
                    f"visits must be a whole number >= 0, got {edge.visits!r}"
                )

    def state(self, sid: str) -> SkillState:
        """The state ``sid`` (``KeyError`` naming the skill if absent)."""
        try:
            return self.states[sid]
        except KeyError:
            raise KeyError(f"skill {self.name!r} has no state {sid!r}") from None

    def is_goal(self, sid: str) -> bool:
        """Whether ``sid`` is a goal state."""
        return sid in self.goal_states

    def is_initiate(self, sid: str) -> bool:
        """Whether ``sid`` is an initiate state."""
        return sid in self.initiate_states

    def outgoing(self, sid: str) -> tuple[Transition, ...]:
        """Edges leaving ``sid``, strongest first (ties in recording order)."""
        edges = [e for e in self.transitions if e.source == sid]
        return tuple(sorted(edges, key=lambda e: -e.count))

    def path(self) -> tuple[str, ...]:
        """State ids from an initiate state to a goal state along the most reinforced edges.

        The most probable path, where each edge's probability is its count over the counts
        leaving its source (Dijkstra on ``-log p``); among equally probable routes (to 1e-9),
        the one whose first differing state was recorded first.
        A skill without a goal reachable from an initiate state returns the longest chain
        the strongest edges give (so a trained-but-unfinished skill still plays).
        """
        if not self.initiate_states:
            return ()
        order = {sid: k for k, sid in enumerate(self.states)}
        totals: dict[str, float] = {}
        for edge in self.transitions:
            totals[edge.source] = totals.get(edge.source, 0.0) + edge.count
        best: dict[str, tuple[str, ...]] = {}
        # (cost rounded for ties, recording order of the route, cost, route)
        Entry = tuple[float, tuple[int, ...], float, tuple[str, ...]]
        frontier: list[Entry] = [(0.0, (order[s],), 0.0, (s,)) for s in self.initiate_states]
        while frontier:
            frontier.sort()
            _, ranks, cost, route = frontier.pop(0)
            here = route[-1]
            if here in best:
                continue
            best[here] = route
            if self.is_goal(here):
                return route
            for edge in self.outgoing(here):
                if edge.target in best or edge.count <= 0:
                    continue
                step = cost - math.log(edge.count / totals[here])
                frontier.append(
                    (round(step, 9), (*ranks, order[edge.target]), step, (*route, edge.target))
                )
        return max(best.values(), key=len)

    def keyframe_positions(self) -> list[tuple[float, float, float]]:
        """End-effector positions of the keyframes along ``path()`` that have one."""
        return [p for p in (self.states[s].end_effector for s in self.path()) if p is not None]


def state_id(skill_name: str, values: Mapping[str, float], salt: int = 0) -> str:
    """A stable id for a new keyframe: a hash of the skill, its values and ``salt``."""
    text = skill_name + "|" + "|".join(f"{k}={values[k]:.9g}" for k in sorted(values))
    return hashlib.md5(f"{text}|{salt}".encode()).hexdigest()


def reinforce(skill: Skill, route: Sequence[str], amount: float = 1.0) -> Skill:
    """The skill with every edge along ``route`` reinforced by ``amount`` (added if new)."""
    edges = list(skill.transitions)
    for source, target in itertools.pairwise(route):
        for k, edge in enumerate(edges):
            if edge.source == source and edge.target == target:
                edges[k] = replace(edge, count=edge.count + amount)
                break
        else:
            edges.append(Transition(source, target, amount))
    return replace(skill, transitions=tuple(edges))


def with_states(skill: Skill, states: Iterable[SkillState]) -> Skill:
    """The skill with ``states`` added (or replaced, by id)."""
    merged = dict(skill.states)
    for state in states:
        merged[state.id] = state
    return replace(skill, states=merged)


def staged_keyframes(skill: Skill, repetitions: int) -> tuple[str, ...]:
    """The paper's staged set K (§IV-3): the first ``repetitions`` states of ``path()`` that
    are not goal states, in path order. Played forward, then back to the start."""
    if isinstance(repetitions, bool) or not isinstance(repetitions, int) or repetitions < 0:
        raise ValueError(f"repetitions must be an int >= 0, got {repetitions!r}")
    return tuple(s for s in skill.path() if not skill.is_goal(s))[:repetitions]


def stage_count(skill: Skill) -> int:
    """How many keyframes a staged demonstration of ``skill`` grows to: the states of its
    path that are not goals (0: there is nothing to demonstrate in stages)."""
    return sum(1 for s in skill.path() if not skill.is_goal(s))
