"""An observation given the task view its caller has read already: the same observation and
decision as one that reads the snapshot itself, and a view of another snapshot refused."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from planhelpers import AGENT, grid_keyframes, grid_tree, role_force

from cobench.planning import Observation, ObservationError, RolePlanner, read_task_view
from cobench.tasks import load_task


def _observe(snapshot: Any, roles: int = 2, **extra: Any) -> Observation:
    """An observation of a grid task of ``roles`` roles, its first role the most contested."""
    return Observation(
        t=1.25,
        agent=AGENT,
        snapshot=snapshot,
        force=role_force([0.7] + [0.2] * (roles - 1)),
        keyframes=grid_keyframes(roles),
        seed=4,
        **extra,
    )


@pytest.mark.parametrize("mode", ["student", "peer", "instructor"])
def test_a_given_view_gives_the_observation_and_decision_of_a_read_one(mode: str) -> None:
    tree = grid_tree(3)
    tree.claim("r1", AGENT)
    snapshot = tree.snapshot()
    read = _observe(snapshot, 3, role="r1")
    given = _observe(snapshot, 3, role="r1", view=read_task_view(snapshot))
    assert given.tree == read.tree
    assert given.lessons == read.lessons
    assert given.positions.keys() == read.positions.keys()
    for name, positions in read.positions.items():
        assert given.positions[name].tobytes() == positions.tobytes()
    planner = RolePlanner(mode)
    assert planner.decide(given).to_dict() == planner.decide(read).to_dict()


def test_the_view_is_not_a_field_and_replace_reads_the_snapshot_again() -> None:
    tree = grid_tree(2)
    first = tree.snapshot()
    observation = _observe(first, view=read_task_view(first))
    assert "view" not in {f.name for f in dataclasses.fields(Observation)}
    tree.claim("r0", AGENT)
    later = dataclasses.replace(observation, snapshot=tree.snapshot(), role="r0")
    assert later.tree.version == 1
    assert later.tree.role("r0").owners == {AGENT}


def test_a_view_of_another_version_is_refused() -> None:
    tree = grid_tree(2)
    stale = read_task_view(tree.snapshot())
    tree.claim("r0", AGENT)
    with pytest.raises(ObservationError, match=r"version 0.*version 1.*this very snapshot"):
        _observe(tree.snapshot(), role="r0", view=stale)


def test_a_view_of_another_task_is_refused() -> None:
    other = read_task_view(load_task("construction").snapshot())
    with pytest.raises(ObservationError, match=r"task 'construction'.*task 'grid'"):
        _observe(grid_tree(2).snapshot(), view=other)


def test_a_view_that_is_not_a_task_view_is_refused() -> None:
    snapshot = grid_tree(2).snapshot()
    with pytest.raises(ObservationError, match="view must be a TaskView"):
        _observe(snapshot, view=snapshot)


@pytest.mark.parametrize("snapshot", [None, {"version": 0, "root": {}}, {"task": "grid"}])
def test_a_bad_snapshot_is_refused_as_without_a_view(snapshot: Any) -> None:
    view = read_task_view(grid_tree(2).snapshot())
    with pytest.raises(ObservationError) as without:
        _observe(snapshot)
    with pytest.raises(ObservationError) as given:
        _observe(snapshot, view=view)
    assert str(given.value) == str(without.value)


def test_the_keyframes_are_still_checked_with_a_given_view() -> None:
    snapshot = grid_tree(2).snapshot()
    with pytest.raises(ObservationError, match="positions must be finite"):
        Observation(
            t=0.0,
            agent=AGENT,
            snapshot=snapshot,
            force=role_force([0.0, 0.0]),
            keyframes={"k0_0": np.array([[np.nan, 0.0]])},
            view=read_task_view(snapshot),
        )
