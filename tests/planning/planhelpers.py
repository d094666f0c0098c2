"""Shared builders for the planner tests: grid tasks, table forces, observations.

A *grid task* has roles ``r0 .. r{n-1}``, each a sequence of skill nodes ``r{i}s{j}`` that
run skills ``k{i}_{j}``; skill ``k{i}_{j}`` has one keyframe at ``(i, j)`` (or several, when
asked), so a force given per position sets exactly which role's next skill feels what.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from cobench.planning import Observation
from cobench.tasks import TaskTree, parse_definition

AGENT = "robot"


def grid_tree(roles: int, skills: int = 2) -> TaskTree:
    """A fresh grid task tree (see the module docstring)."""
    children = [
        {
            "id": f"r{i}",
            "kind": "sequence",
            "children": [
                {"id": f"r{i}s{j}", "kind": "skill", "skill": f"k{i}_{j}"} for j in range(skills)
            ],
        }
        for i in range(roles)
    ]
    return TaskTree(
        parse_definition(
            {"name": "grid", "root": {"id": "all", "kind": "parallel", "children": children}}
        )
    )


def grid_keyframes(roles: int, skills: int = 2, per_skill: int = 1) -> dict[str, np.ndarray]:
    """Skill ``k{i}_{j}`` -> ``per_skill`` keyframes at ``(i, j + m/100)``."""
    return {
        f"k{i}_{j}": np.array([(float(i), j + m / 100) for m in range(per_skill)])
        for i in range(roles)
        for j in range(skills)
    }


def table_force(table: Mapping[tuple[float, ...], float]) -> Callable[[np.ndarray], np.ndarray]:
    """A force that is ``table[point]`` at the listed points and 0 elsewhere."""

    def force(points: np.ndarray) -> np.ndarray:
        return np.array([table.get(tuple(float(x) for x in p), 0.0) for p in points])

    return force


def role_force(values: Sequence[float], skill: int = 0) -> Callable[[np.ndarray], np.ndarray]:
    """In a grid task: force ``values[i]`` at the keyframe of skill ``skill`` of role ``i``."""
    return table_force({(float(i), float(skill)): v for i, v in enumerate(values)})


def zero_force(points: np.ndarray) -> np.ndarray:
    """No other agent exerts any force."""
    return np.zeros(len(points))


def observe(
    tree: TaskTree | dict[str, Any], force: Callable[..., Any] = zero_force, **kw: Any
) -> Observation:
    """An observation of ``tree`` (a TaskTree or a snapshot) by :data:`AGENT` at t = 1."""
    snapshot = tree.snapshot() if isinstance(tree, TaskTree) else tree
    kw.setdefault("t", 1.0)
    kw.setdefault("agent", AGENT)
    return Observation(snapshot=snapshot, force=force, **kw)
