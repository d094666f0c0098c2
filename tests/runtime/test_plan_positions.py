"""Where a plan's skill works, as the executive samples it every decision: keyframes that follow
the objects and the arm's base, the workspace around them, and arrays that are the caller's.
The workspace is reused while the world stands still; reused or not, it is what computing it
afresh gives, to the bit."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np
import pytest

from cobench.planning import read_task_view
from cobench.robot.kinematics import tcp_position
from cobench.robot.youbot import YOUBOT_ARM
from cobench.runtime.executive import NodePlan, keyframe_positions, plan_nodes
from cobench.runtime.executive.plans import workspace_positions
from cobench.runtime.nodes.planner import LayoutWorld
from cobench.scene import layout
from cobench.skills.features import joint_target, relative_offset, state_reference
from cobench.skills.library import shipped_library
from cobench.tasks import load_task

Shift = tuple[float, float, float]


def blocks(shift: Shift = (0.0, 0.0, 0.0), moves: Mapping[str, Shift] | None = None) -> LayoutWorld:
    """The blocks at the layout's places, all shifted by ``shift`` (m), and each named in
    ``moves`` by its own shift besides."""
    moves = moves or {}
    return LayoutWorld(
        {
            name: centre + np.array(shift) + np.array(moves.get(name, (0.0, 0.0, 0.0)))
            for name, centre in LayoutWorld().positions.items()
        }
    )


@pytest.fixture(scope="module")
def plans() -> dict[str, NodePlan]:
    view = read_task_view(load_task("construction").snapshot())
    library = shipped_library()
    return plan_nodes(view, {leaf.skill: library.load(leaf.skill) for leaf in view.leaves.values()})


def shifted_base(offset: tuple[float, float, float]) -> Callable[[str], np.ndarray]:
    """The layout's arm base poses, moved by ``offset`` (m)."""

    def base_pose(arm: str) -> np.ndarray:
        pose = layout.arm_base_pose(arm)
        pose[:3, 3] += offset
        return pose

    return base_pose


def test_keyframes_are_the_taught_offsets_from_the_objects_where_they_are_now(
    plans: dict[str, NodePlan],
) -> None:
    plan = plans["push_blue"]
    skill = plan.skill
    for world in (blocks(), blocks((0.05, -0.02, 0.0)), blocks((0.05, -0.02, 0.0))):
        expected = []
        for sid in skill.path():
            state = skill.state(sid)
            reference = state_reference(skill, state)
            assert reference is not None
            offset = relative_offset(state.values, reference)
            assert offset is not None
            expected.append(world.object_position(reference) + offset)
        got = keyframe_positions(plan, world, layout.arm_base_pose)
        assert got.tobytes() == np.array(expected).tobytes()


def test_a_joint_keyframe_is_the_forward_kinematics_on_the_base_asked_for(
    plans: dict[str, NodePlan],
) -> None:
    plan = plans["rest_join"]
    rest = np.array([(j.lower + j.upper) / 2 for j in YOUBOT_ARM.joints])
    q = joint_target(plan.skill.state(plan.skill.path()[0]).values, plan.arm, rest)
    for offset in ((0.0, 0.0, 0.0), (0.2, -0.1, 0.05), (0.0, 0.0, 0.0)):
        base_pose = shifted_base(offset)
        got = keyframe_positions(plan, blocks(), base_pose)
        assert got.tobytes() == tcp_position(q, base=base_pose(plan.arm)).reshape(1, 3).tobytes()


def test_the_arrays_handed_out_are_the_callers_to_change(plans: dict[str, NodePlan]) -> None:
    for node in ("rest_join", "pickup_red"):
        plan = plans[node]
        first = keyframe_positions(plan, blocks(), layout.arm_base_pose)
        kept = first.copy()
        first[:] = 99.0
        assert np.array_equal(keyframe_positions(plan, blocks(), layout.arm_base_pose), kept)
        work = workspace_positions(
            plan, blocks(), layout.arm_base_pose, path_step=0.03, object_radius=0.03
        )
        kept = work.copy()
        work[:] = -1.0
        again = workspace_positions(
            plan, blocks(), layout.arm_base_pose, path_step=0.03, object_radius=0.03
        )
        assert np.array_equal(again, kept)


def test_the_workspace_is_each_object_with_a_ring_then_the_path_in_steps(
    plans: dict[str, NodePlan],
) -> None:
    plan = plans["push_blue"]  # relative to the blue block, then to the green one
    world = blocks((0.01, 0.02, 0.0))
    keyframes = keyframe_positions(plan, world, layout.arm_base_pose)
    bare = workspace_positions(
        plan, world, layout.arm_base_pose, path_step=None, object_radius=None
    )
    assert np.array_equal(bare, keyframes)

    work = workspace_positions(
        plan, world, layout.arm_base_pose, path_step=0.02, object_radius=0.04
    )
    for k, name in enumerate(("blue_block", "green_block")):
        centre = world.object_position(name)
        block = work[9 * k : 9 * (k + 1)]
        assert np.array_equal(block[0], centre)
        np.testing.assert_allclose(np.linalg.norm(block[1:] - centre, axis=1), 0.04)
        np.testing.assert_allclose(block[1:, 2], centre[2])
    path = work[18:]
    assert np.array_equal(path[0], keyframes[0])
    assert np.array_equal(path[-1], keyframes[-1])  # the goal keyframe last
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert steps.max() <= 0.02 + 1e-12
    assert all(any(np.array_equal(p, k) for p in path) for k in keyframes)


def test_an_object_the_world_does_not_know_leaves_its_points_out(
    plans: dict[str, NodePlan],
) -> None:
    no_green = blocks()
    del no_green.positions["green_block"]
    plan = plans["push_blue"]
    keyframes = keyframe_positions(plan, no_green, layout.arm_base_pose)
    assert keyframes.shape == (1, 3)  # the blue block's keyframe only
    work = workspace_positions(
        plan, no_green, layout.arm_base_pose, path_step=0.03, object_radius=0.03
    )
    assert work.shape == (10, 3)  # the blue block, its ring, its keyframe


def reference_workspace(
    plan: NodePlan,
    world: LayoutWorld,
    base_pose: Callable[[str], np.ndarray],
    path_step: float | None,
    object_radius: float | None,
) -> np.ndarray:
    """The workspace computed from scratch, point by point, as its definition says."""
    keyframes = keyframe_positions(plan, world, base_pose)
    parts: list[np.ndarray] = []
    if object_radius is not None:
        angles = np.linspace(0.0, 2 * np.pi, 8, endpoint=False)
        ring = np.array([np.array([np.cos(a), np.sin(a), 0.0]) * object_radius for a in angles])
        for name in _objects(plan):
            centre = world.object_position(name)
            parts += [centre.reshape(1, 3), centre + ring]
    for k in range(len(keyframes)):
        point = keyframes[k]
        if k and path_step is not None:
            previous = keyframes[k - 1]
            delta = point - previous
            gaps = math.ceil(math.sqrt(float(delta.dot(delta))) / path_step)
            if gaps > 1:
                steps = np.arange(1, gaps, dtype=np.float64) / gaps
                parts.append(previous + (point - previous) * steps[:, None])
        parts.append(point.reshape(1, 3))
    return np.concatenate(parts) if parts else np.zeros((0, 3))


def _objects(plan: NodePlan) -> list[str]:
    """The objects ``plan``'s keyframes are relative to, in path order of first use."""
    found = [state_reference(plan.skill, plan.skill.state(sid)) for sid in plan.skill.path()]
    return list(dict.fromkeys(name for name in found if name is not None))


WORLDS: list[tuple[dict[str, Shift], Shift]] = [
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
    for moves, offset in WORLDS:
        world, base_pose = blocks(moves=moves), shifted_base(offset)
        for plan in plans.values():
            got = workspace_positions(
                plan, world, base_pose, path_step=path_step, object_radius=object_radius
            )
            expected = reference_workspace(plan, world, base_pose, path_step, object_radius)
            assert got.shape == expected.shape
            assert got.tobytes() == expected.tobytes(), (plan.node, moves, offset)


def test_a_remembered_workspace_is_the_caller_s_own_to_change(
    plans: dict[str, NodePlan],
) -> None:
    plan = plans["push_blue"]
    args = (plan, blocks(), layout.arm_base_pose)
    expected = reference_workspace(*args, 0.03, 0.03)
    first = workspace_positions(*args, path_step=0.03, object_radius=0.03)
    assert first.flags.writeable
    first[:] = 0.0  # a caller's change reaches neither what is remembered nor the next caller
    again = workspace_positions(*args, path_step=0.03, object_radius=0.03)
    assert again.tobytes() == expected.tobytes()
    again[:] = 1.0
    other = workspace_positions(*args, path_step=0.03, object_radius=0.04)
    assert other.shape == expected.shape
    assert not np.array_equal(other, expected)
    assert workspace_positions(*args, path_step=0.03, object_radius=0.03).tobytes() == (
        expected.tobytes()
    )


def test_a_zero_radius_of_either_sign_is_not_mixed_up(plans: dict[str, NodePlan]) -> None:
    plan = plans["push_blue"]
    args = (plan, blocks(), layout.arm_base_pose)
    for radius in (0.0, -0.0, 0.0):
        got = workspace_positions(*args, path_step=None, object_radius=radius)
        expected = reference_workspace(*args, None, radius)
        assert got.tobytes() == expected.tobytes()
