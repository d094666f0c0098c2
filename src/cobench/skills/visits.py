"""Confirmed executions counted into a skill's state graph (paper §III-C: "as skills are
executed, more densely populated paths are created"). Pure: no simulator, no disk.

An execution whose goal was confirmed in the world adds to the ``visits`` of every state it
went through and of every transition it took. Visits are a record of use: they are kept
apart from the transition counts that :meth:`~cobench.skills.model.Skill.path` follows, so
counting an execution never changes a state's values, its end-effector position or the
path the skill plays. (Reinforcing the counts themselves can change the path of a skill
without a reachable goal; ``trainer.record_execution`` does that on purpose.)
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import replace

from cobench.skills.model import Skill

__all__ = ["check_route", "check_times", "count_execution"]


def check_times(times: object) -> int:
    """``times`` if it is a whole number >= 1 (an ``int``, not a ``bool``), else ``ValueError``."""
    if isinstance(times, bool) or not isinstance(times, int) or times < 1:
        raise ValueError(
            f"times must be a whole number >= 1 (how many confirmed executions), got {times!r}"
        )
    return times


def check_route(skill: Skill, states: Iterable[str]) -> tuple[str, ...]:
    """``states`` as a tuple if an execution of ``skill`` can have gone through them.

    That is: at least one state, every one a state of the skill, the first an initiate state
    and each next one the target of a transition from the one before (the ids of
    ``skill.path()`` always are). Otherwise ``ValueError`` naming the skill and the first
    state that does not fit.
    """
    if isinstance(states, str | bytes):
        raise ValueError(
            f"skill {skill.name!r}: expected a sequence of state ids, got one string {states!r}"
        )
    route = tuple(states)
    if not route:
        raise ValueError(f"skill {skill.name!r}: an execution goes through at least one state")
    for k, sid in enumerate(route):
        if not isinstance(sid, str) or sid not in skill.states:
            raise ValueError(
                f"skill {skill.name!r}: state {k} of the execution, {sid!r}, is not one of its "
                f"{len(skill.states)} states"
            )
    if not skill.is_initiate(route[0]):
        raise ValueError(
            f"skill {skill.name!r}: an execution starts at an initiate state "
            f"{list(skill.initiate_states)}, not at {route[0]!r}"
        )
    for k, (source, target) in enumerate(itertools.pairwise(route), start=1):
        if not any(e.target == target for e in skill.outgoing(source)):
            raise ValueError(
                f"skill {skill.name!r}: state {k} of the execution, {target!r}, does not follow "
                f"{source!r}: no transition {source!r} -> {target!r} in the skill's graph"
            )
    return route


def _taken(skill: Skill, source: str, target: str) -> int:
    """The index of the edge an execution from ``source`` to ``target`` took: the strongest
    (the first recorded among equals), as :meth:`Skill.outgoing` orders them."""
    edges = skill.transitions
    found = [k for k, e in enumerate(edges) if e.source == source and e.target == target]
    return min(found, key=lambda k: (-edges[k].count, k))


def count_execution(skill: Skill, states: Iterable[str], times: int = 1) -> Skill:
    """The skill with ``times`` confirmed executions through ``states`` counted.

    Every state of the route gains ``times`` visits (a state the route passes twice, twice
    that), and so does, for each step, the transition it took (of parallel edges with
    different actions, the strongest). Values, positions, transition counts, the revision
    and the played path are unchanged. ``ValueError`` (see :func:`check_route` and
    :func:`check_times`) if the route or ``times`` is not one.
    """
    times = check_times(times)
    route = check_route(skill, states)
    state_visits = dict.fromkeys(skill.states, 0)
    for sid in route:
        state_visits[sid] += times
    edge_visits = [0] * len(skill.transitions)
    for source, target in itertools.pairwise(route):
        edge_visits[_taken(skill, source, target)] += times
    states_after = {
        sid: replace(state, visits=state.visits + state_visits[sid]) if state_visits[sid] else state
        for sid, state in skill.states.items()
    }
    edges_after = tuple(
        replace(edge, visits=edge.visits + edge_visits[k]) if edge_visits[k] else edge
        for k, edge in enumerate(skill.transitions)
    )
    return replace(skill, states=states_after, transitions=edges_after)
