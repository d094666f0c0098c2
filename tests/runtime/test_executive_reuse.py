"""What the executive reuses from one decision to the next: the task view while the snapshot is
the same. Reused, it is what reading the snapshot afresh gives; after any change, it is read
afresh."""

from __future__ import annotations

import copy
import functools
from collections.abc import Mapping
from typing import Any

import pytest

from cobench.planning import ObservationError, RolePlanner, read_task_view
from cobench.robot.controller import FakeArmController
from cobench.runtime.executive import CooperativeExecutive, Senses, plan_nodes, zero_force
from cobench.runtime.nodes.planner import LayoutWorld
from cobench.scene import layout
from cobench.skills.features import retarget
from cobench.skills.library import shipped_library
from cobench.skills.model import Skill
from cobench.tasks import TaskTree, load_task

ARMS = ("left_arm", "right_arm")


@functools.cache
def skills() -> Mapping[str, Skill]:
    library = shipped_library()
    return {name: library.load(name) for name in library.names()}


def _executive(tree: TaskTree) -> CooperativeExecutive:
    plans = plan_nodes(read_task_view(tree.snapshot()), skills())
    return CooperativeExecutive(
        "robot",
        RolePlanner("peer"),
        tree,
        plans,
        {arm: FakeArmController(q0=layout.REST_POSE) for arm in ARMS},
        LayoutWorld(),
        {},
        layout.arm_base_pose,
        {arm: retarget(skills()["rest"], arm) for arm in ARMS},
    )


def _same_view(a: Any, b: Any) -> bool:
    return bool(a.version == b.version and a.roles == b.roles and dict(a.status) == b.status)


def test_the_task_view_follows_every_change_of_the_snapshot() -> None:
    tree = load_task("construction")
    executive = _executive(tree)
    senses = Senses(0.0, zero_force)
    first = executive.observe(senses, tree.snapshot())
    again = executive.observe(senses, tree.snapshot())
    assert again.tree is first.tree  # the same snapshot: the view is reused
    tree.claim("join_bases", "robot")
    claimed = executive.observe(senses, tree.snapshot())
    assert claimed.role == "join_bases"
    assert _same_view(claimed.tree, read_task_view(tree.snapshot()))


def test_a_snapshot_changed_in_place_is_read_again() -> None:
    tree = load_task("construction")
    executive = _executive(tree)
    senses = Senses(0.0, zero_force)
    snapshot = tree.snapshot()
    executive.observe(senses, snapshot)
    role = snapshot["root"]["children"][0]
    role["owner"] = "robot"  # the very dict read before, now claimed
    for child in role["children"]:
        child["owner"], child["status"] = "robot", "claimed"
    role["status"] = "claimed"
    changed = executive.observe(senses, snapshot)
    assert changed.role == "join_bases"
    assert _same_view(changed.tree, read_task_view(copy.deepcopy(snapshot)))


def test_a_snapshot_equal_but_for_the_type_of_its_version_is_refused_as_ever() -> None:
    tree = load_task("construction")
    tree.claim("join_bases", "robot")  # version 1, which equals True
    executive = _executive(tree)
    senses = Senses(0.0, zero_force)
    snapshot = tree.snapshot()
    executive.observe(senses, snapshot)
    bad = {**snapshot, "version": True}
    with pytest.raises(ObservationError, match="'version' must be an int"):
        executive.observe(senses, bad)
