"""What the executive reuses from one decision to the next: a plan's workspace while the world
stands still, the task view while the snapshot is the same. Reused, each is what computing it
afresh gives, to the bit; after any change, it is computed afresh."""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pytest

from cobench.planning import ObservationError, RolePlanner, read_task_view
from cobench.robot.controller import FakeArmController
from cobench.runtime.executive import CooperativeExecutive, NodePlan, Senses, plan_nodes, zero_force
from cobench.runtime.executive.plans import (
    keyframe_positions,
    shared_workspace_positions,
    workspace_positions,
)
from cobench.scene import layout
from cobench.skills.features import retarget, state_reference
from cobench.skills.library import shipped_library
from cobench.skills.model import Skill
from cobench.tasks import TaskTree, load_task

ARMS = ("left_arm", "right_arm")


class Blocks:
    """The blocks at the layout's places, each shifted by ``shifts[name]`` (m)."""

    def __init__(self, shifts: Mapping[str, tuple[float, float, float]] | None = None) -> None:
        self.shifts = dict(shifts or {})

    def object_position(self, name: str) -> np.ndarray:
        spec = layout.block(name)
        centre = np.array([*spec.position, spec.half_size[2]])
        shifted: np.ndarray = centre + np.array(self.shifts.get(name, (0.0, 0.0, 0.0)))
        return shifted


@functools.cache
def skills() -> Mapping[str, Skill]:
    library = shipped_library()
    return {name: library.load(name) for name in library.names()}


@pytest.fixture(scope="module")
def plans() -> dict[str, NodePlan]:
    return plan_nodes(read_task_view(load_task("construction").snapshot()), skills())


def moved_base(offset: tuple[float, float, float]) -> Callable[[str], np.ndarray]:
    def base_pose(arm: str) -> np.ndarray:
        pose = layout.arm_base_pose(arm)
        pose[:3, 3] += offset
        return pose

    return base_pose


def reference_workspace(
    plan: NodePlan,
    world: Blocks,
    base_pose: Callable[[str], np.ndarray],
    path_step: float | None,
    object_radius: float | None,
) -> np.ndarray:
    """The workspace computed from scratch, point by point, as its definition says."""
    keyframes = keyframe_positions(plan, world, base_pose)
    blocks: list[np.ndarray] = []
    if object_radius is not None:
        angles = np.linspace(0.0, 2 * np.pi, 8, endpoint=False)
        ring = np.array([np.array([np.cos(a), np.sin(a), 0.0]) * object_radius for a in angles])
        for name in _objects(plan):
            centre = world.object_position(name)
            blocks += [centre.reshape(1, 3), centre + ring]
    for k in range(len(keyframes)):
        point = keyframes[k]
        if k and path_step is not None:
            previous = keyframes[k - 1]
            delta = point - previous
            gaps = math.ceil(math.sqrt(float(delta.dot(delta))) / path_step)
            if gaps > 1:
                steps = np.arange(1, gaps, dtype=np.float64) / gaps
                blocks.append(previous + (point - previous) * steps[:, None])
        blocks.append(point.reshape(1, 3))
    return np.concatenate(blocks) if blocks else np.zeros((0, 3))


def _objects(plan: NodePlan) -> list[str]:
    """The objects ``plan``'s keyframes are relative to, in path order of first use."""
    found = [state_reference(plan.skill, plan.skill.state(sid)) for sid in plan.skill.path()]
    return list(dict.fromkeys(name for name in found if name is not None))


WORLDS: list[tuple[dict[str, tuple[float, float, float]], tuple[float, float, float]]] = [
    ({}, (0.0, 0.0, 0.0)),
    ({}, (0.0, 0.0, 0.0)),  # the same again: reused
    ({"blue_block": (1e-13, 0.0, 0.0)}, (0.0, 0.0, 0.0)),  # a jitter of the blue block
    ({"blue_block": (1e-13, 0.0, 0.0)}, (0.0, 0.0, 0.0)),
    ({"green_block": (0.0, -0.04, 0.0)}, (0.0, 0.0, 0.0)),
    ({"red_block": (0.02, 0.01, 0.0)}, (0.0, 0.0, 0.0)),
    ({}, (0.0, 1e-12, 0.0)),  # the base moved a hair
    ({}, (0.1, 0.0, 0.0)),
    ({}, (0.0, 0.0, 0.0)),  # and back
]


@pytest.mark.parametrize("steps", [(0.03, 0.03), (0.02, 0.05), (None, 0.03), (0.03, None)])
def test_the_workspace_reused_or_not_is_the_one_computed_from_scratch(
    plans: dict[str, NodePlan], steps: tuple[float | None, float | None]
) -> None:
    path_step, object_radius = steps
    for shifts, offset in WORLDS:
        world, base_pose = Blocks(shifts), moved_base(offset)
        for plan in plans.values():
            got = shared_workspace_positions(
                plan, world, base_pose, path_step=path_step, object_radius=object_radius
            )
            expected = reference_workspace(plan, world, base_pose, path_step, object_radius)
            assert got.shape == expected.shape
            assert got.tobytes() == expected.tobytes(), (plan.node, shifts, offset)
            public = workspace_positions(
                plan, world, base_pose, path_step=path_step, object_radius=object_radius
            )
            assert public.tobytes() == expected.tobytes()


def test_a_reused_workspace_is_shared_read_only_and_the_public_one_is_a_copy(
    plans: dict[str, NodePlan],
) -> None:
    plan = plans["push_blue"]
    args = (plan, Blocks(), layout.arm_base_pose)
    first = shared_workspace_positions(*args, path_step=0.03, object_radius=0.03)
    again = shared_workspace_positions(*args, path_step=0.03, object_radius=0.03)
    assert again is first
    assert not first.flags.writeable
    public = workspace_positions(*args, path_step=0.03, object_radius=0.03)
    assert public.flags.writeable
    assert public is not first
    other = shared_workspace_positions(*args, path_step=0.03, object_radius=0.04)
    assert other is not first
    assert other.shape == first.shape
    assert not np.array_equal(other, first)


def test_a_zero_radius_of_either_sign_is_not_mixed_up(plans: dict[str, NodePlan]) -> None:
    plan = plans["push_blue"]
    args = (plan, Blocks(), layout.arm_base_pose)
    for radius in (0.0, -0.0, 0.0):
        got = shared_workspace_positions(*args, path_step=None, object_radius=radius)
        expected = reference_workspace(*args, None, radius)
        assert got.tobytes() == expected.tobytes()


def _executive(tree: TaskTree) -> CooperativeExecutive:
    plans = plan_nodes(read_task_view(tree.snapshot()), skills())
    return CooperativeExecutive(
        "robot",
        RolePlanner("peer"),
        tree,
        plans,
        {arm: FakeArmController(q0=layout.REST_POSE) for arm in ARMS},
        Blocks(),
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
