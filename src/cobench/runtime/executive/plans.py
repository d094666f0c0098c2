"""Which arm runs each skill node of a task, with which skill, and where its keyframes are.

A task names skills; the executive needs, per skill node, the skill as its arm will play it.
A role's arm is the arm its skills were taught on; a joint-space skill taught on another arm
(the construction task's ``rest``, taught on the left arm, also ends the right arm's role) is
retargeted to the role's arm (:func:`cobench.skills.features.retarget`).

Keyframe positions are what the planner samples the social force at: an object-relative
keyframe is where its object is *now* plus the taught offset (the skill follows the object),
any other is the forward kinematics of its joint values on the arm's base.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cobench.planning import TaskView
from cobench.robot.kinematics import tcp_position
from cobench.robot.youbot import YOUBOT_ARM, ArmSpec
from cobench.skills.features import (
    World,
    feature_arm,
    joint_target,
    relative_offset,
    retarget,
    state_reference,
)
from cobench.skills.model import Skill

FloatArray = NDArray[np.float64]

BasePose = Callable[[str], FloatArray]
"""``arm name -> 4x4`` world pose of the arm's base (``cobench.scene.layout.arm_base_pose``)."""


class PlanError(ValueError):
    """A task cannot be run with these skills: a missing skill, or a role without an arm."""


@dataclass(frozen=True, slots=True)
class NodePlan:
    """How one skill node is run.

    Attributes:
        node: the skill node id.
        role: the role (root child) it belongs to.
        skill: the skill, driving ``arm``.
        arm: the arm that plays it.
    """

    node: str
    role: str
    skill: Skill
    arm: str


def _is_joint_space(skill: Skill) -> bool:
    return all(state_reference(skill, state) is None for state in skill.states.values())


def plan_nodes(
    view: TaskView, skills: Mapping[str, Skill], spec: ArmSpec = YOUBOT_ARM
) -> dict[str, NodePlan]:
    """A :class:`NodePlan` for every skill node of ``view``; :class:`PlanError` if a skill is
    missing or a role's skills name no arm."""
    missing = sorted({leaf.skill for leaf in view.leaves.values()} - set(skills))
    if missing:
        raise PlanError(
            f"task {view.task!r} runs skills {missing} that are not in the library "
            f"(it has {sorted(skills)})"
        )
    plans: dict[str, NodePlan] = {}
    for role in view.roles:
        arms = [feature_arm(skills[leaf.skill].features, spec) for leaf in role.leaves]
        taught = [
            arm
            for arm, leaf in zip(arms, role.leaves, strict=True)
            if arm is not None and not _is_joint_space(skills[leaf.skill])
        ]
        named = [arm for arm in arms if arm is not None]
        role_arm = taught[0] if taught else (named[0] if named else None)
        if role_arm is None:
            raise PlanError(f"role {role.id!r}: none of its skills names an arm")
        for leaf, arm in zip(role.leaves, arms, strict=True):
            skill = skills[leaf.skill]
            if arm is None or (arm != role_arm and _is_joint_space(skill)):
                skill, arm = retarget(skill, role_arm, spec), role_arm
            plans[leaf.id] = NodePlan(leaf.id, role.id, skill, arm)
    return plans


def keyframe_positions(
    plan: NodePlan, world: World, base_pose: BasePose, spec: ArmSpec = YOUBOT_ARM
) -> FloatArray:
    """World positions (K, 3) of the TCP at each keyframe of ``plan``'s path, as things are
    now; a keyframe relative to an object the world does not know is left out."""
    skill = plan.skill
    base = base_pose(plan.arm)
    rest = np.array([(j.lower + j.upper) / 2 for j in spec.joints])
    points: list[FloatArray] = []
    for sid in skill.path():
        state = skill.state(sid)
        reference = state_reference(skill, state)
        if reference is not None:
            offset = relative_offset(state.values, reference)
            try:
                centre = np.asarray(world.object_position(reference), dtype=np.float64)
            except KeyError:
                continue
            assert offset is not None
            points.append(centre + offset)
        else:
            q = joint_target(state.values, plan.arm, rest, spec)
            points.append(tcp_position(q, spec, base))
    return np.array(points, dtype=np.float64).reshape(-1, 3)


def workspace_positions(
    plan: NodePlan,
    world: World,
    base_pose: BasePose,
    *,
    path_step: float | None,
    object_radius: float | None,
    spec: ArmSpec = YOUBOT_ARM,
) -> FloatArray:
    """Where ``plan``'s skill works (K', 3), goal keyframe last: the objects its keyframes are
    relative to, where they are now, each as its centre and eight points on a circle of
    ``object_radius`` (m) around it in the table plane (``None``: no objects), then its
    keyframes in path order with points on the straight line between consecutive ones at most
    ``path_step`` (m) apart (``None``: the keyframes alone)."""
    keyframes = keyframe_positions(plan, world, base_pose, spec)
    points: list[FloatArray] = []
    if object_radius is not None:
        ring = [
            np.array([np.cos(a), np.sin(a), 0.0]) * object_radius
            for a in np.linspace(0.0, 2 * np.pi, 8, endpoint=False)
        ]
        seen: set[str] = set()
        for sid in plan.skill.path():
            reference = state_reference(plan.skill, plan.skill.state(sid))
            if reference is None or reference in seen:
                continue
            seen.add(reference)
            try:
                centre = np.asarray(world.object_position(reference), dtype=np.float64)
            except KeyError:
                continue
            points.extend([centre, *(centre + offset for offset in ring)])
    for k, point in enumerate(keyframes):
        if k and path_step is not None:
            previous = keyframes[k - 1]
            gaps = int(np.ceil(float(np.linalg.norm(point - previous)) / path_step))
            for step in range(1, gaps):
                points.append(previous + (point - previous) * (step / gaps))
        points.append(point)
    return np.array(points, dtype=np.float64).reshape(-1, 3)
