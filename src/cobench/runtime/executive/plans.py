"""Which arm runs each skill node of a task, with which skill, and where its keyframes are.

A task names skills; the executive needs, per skill node, the skill as its arm will play it.
A role's arm is the arm its skills were taught on; a joint-space skill taught on another arm
(the construction task's ``rest``, taught on the left arm, also ends the right arm's role) is
retargeted to the role's arm (:func:`cobench.skills.features.retarget`).

Keyframe positions are what the planner samples the social force at: an object-relative
keyframe is where its object is *now* plus the taught offset (the skill follows the object),
any other is the forward kinematics of its joint values on the arm's base. The executive asks
for them every decision, so what does not depend on the world (a plan's offsets and joint
targets, the forward kinematics of a joint keyframe on a given base) is computed once and
remembered, keyed on exactly what it is computed from; so is a plan's last workspace, with
the exact object positions and base pose it was computed from.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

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


@dataclass(frozen=True, slots=True)
class _Keyframe:
    """One keyframe of a plan's path, as far as it does not depend on the world: the object
    it is relative to and the taught offset from it, or (``reference`` ``None``) the joint
    angles whose forward kinematics place it."""

    reference: str | None
    vector: FloatArray


_CACHE_SIZE = 256
"""Entries each cache below keeps before it starts afresh (a run has a few dozen plans)."""

# Keyed on the identities of a plan and a spec: each entry holds them, so no other object has
# their ids while it is there.
_recipes: dict[tuple[int, int], tuple[NodePlan, ArmSpec, tuple[_Keyframe, ...]]] = {}
_tcp_points: dict[tuple[int, bytes, tuple[int, ...], bytes], tuple[ArmSpec, FloatArray]] = {}
_workspaces: dict[tuple[int, int], tuple[NodePlan, ArmSpec, object, FloatArray]] = {}


def _remember(cache: dict[Any, Any], key: object, value: object) -> None:
    if len(cache) >= _CACHE_SIZE:
        cache.clear()
    cache[key] = value


def _recipe(plan: NodePlan, spec: ArmSpec) -> tuple[_Keyframe, ...]:
    """``plan``'s path as :class:`_Keyframe` s. A plan and its skill are immutable, so this is
    computed once per plan and spec."""
    key = (id(plan), id(spec))
    entry = _recipes.get(key)
    if entry is not None:
        return entry[2]
    skill = plan.skill
    rest = np.array([(j.lower + j.upper) / 2 for j in spec.joints])
    keyframes: list[_Keyframe] = []
    for sid in skill.path():
        state = skill.state(sid)
        reference = state_reference(skill, state)
        if reference is not None:
            offset = relative_offset(state.values, reference)
            assert offset is not None
            keyframes.append(_Keyframe(reference, offset))
        else:
            keyframes.append(_Keyframe(None, joint_target(state.values, plan.arm, rest, spec)))
    for keyframe in keyframes:
        keyframe.vector.setflags(write=False)
    recipe = tuple(keyframes)
    _remember(_recipes, key, (plan, spec, recipe))
    return recipe


def _tcp_point(q: FloatArray, spec: ArmSpec, base: FloatArray) -> FloatArray:
    """``tcp_position(q, spec, base)``, remembered for the exact same ``q`` and ``base``
    (a joint keyframe on an arm's fixed base is the same point every time; a base that
    ``tcp_position`` refuses is never remembered, so it is refused every time)."""
    key = (id(spec), q.tobytes(), base.shape, base.tobytes())
    entry = _tcp_points.get(key)
    if entry is not None:
        return entry[1]
    point = tcp_position(q, spec, base)
    point.setflags(write=False)
    _remember(_tcp_points, key, (spec, point))
    return point


def _centre(world: World, name: str, centres: dict[str, FloatArray | None]) -> FloatArray | None:
    """Where ``world`` says object ``name`` is (looked up once a call), ``None`` if unknown."""
    if name in centres:
        return centres[name]
    try:
        centre: FloatArray | None = np.asarray(world.object_position(name), dtype=np.float64)
    except KeyError:
        centre = None
    centres[name] = centre
    return centre


@dataclass(frozen=True, slots=True)
class _Surroundings:
    """What a plan's points depend on besides the plan: where each object its keyframes are
    relative to is now (``None``: unknown to the world), in path order of first use, and the
    pose of its arm's base (``None``: the plan has no joint keyframe, so it was not asked)."""

    centres: dict[str, FloatArray | None]
    base: FloatArray | None

    def key(self) -> tuple[object, ...]:
        """Exactly these values (shapes and bytes): equal keys give equal points."""
        centres = tuple(
            None if centre is None else (centre.shape, centre.tobytes())
            for centre in self.centres.values()
        )
        base = None if self.base is None else (self.base.shape, self.base.tobytes())
        return (tuple(self.centres), centres, base)


def _surroundings(
    plan: NodePlan, world: World, base_pose: BasePose, recipe: tuple[_Keyframe, ...]
) -> _Surroundings:
    """Ask ``world`` and ``base_pose`` what ``plan``'s points need, in path order: each
    object once, the base once and only for a joint keyframe."""
    centres: dict[str, FloatArray | None] = {}
    base: FloatArray | None = None
    for keyframe in recipe:
        if keyframe.reference is None:
            if base is None:
                base = np.asarray(base_pose(plan.arm), dtype=np.float64)
        else:
            _centre(world, keyframe.reference, centres)
    return _Surroundings(centres, base)


def _keyframe_points(
    recipe: tuple[_Keyframe, ...], around: _Surroundings, spec: ArmSpec
) -> FloatArray:
    points: list[FloatArray] = []
    for keyframe in recipe:
        if keyframe.reference is None:
            assert around.base is not None  # looked up for every recipe with a joint keyframe
            points.append(_tcp_point(keyframe.vector, spec, around.base))
            continue
        centre = around.centres[keyframe.reference]
        if centre is not None:
            points.append(centre + keyframe.vector)
    return np.array(points, dtype=np.float64).reshape(-1, 3)


def keyframe_positions(
    plan: NodePlan, world: World, base_pose: BasePose, spec: ArmSpec = YOUBOT_ARM
) -> FloatArray:
    """World positions (K, 3) of the TCP at each keyframe of ``plan``'s path, as things are
    now; a keyframe relative to an object the world does not know is left out."""
    recipe = _recipe(plan, spec)
    return _keyframe_points(recipe, _surroundings(plan, world, base_pose, recipe), spec)


_RING = np.array(
    [[np.cos(a), np.sin(a), 0.0] for a in np.linspace(0.0, 2 * np.pi, 8, endpoint=False)]
)
"""Eight unit offsets (8, 3) on a circle in the table plane: times a radius, the points
around an object."""
_RING.setflags(write=False)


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
    recipe = _recipe(plan, spec)
    around = _surroundings(plan, world, base_pose, recipe)
    steps = (_exact(path_step), _exact(object_radius))
    cacheable = all(step is not False for step in steps)
    key = (id(plan), id(spec))
    inputs = (steps, around.key()) if cacheable else None
    entry = _workspaces.get(key)
    # Remembered per plan, since the executive asks every decision and most skills' objects
    # and every arm's base stand still between decisions. Valid: the points are a function of
    # the plan and spec (immutable), the two steps and the surroundings, all compared exactly.
    if entry is not None and entry[2] == inputs:
        return entry[3].copy()
    points = _workspace_points(recipe, around, spec, path_step, object_radius)
    if cacheable:
        _remember(_workspaces, key, (plan, spec, inputs, points.copy()))
    return points


def _exact(value: float | None) -> tuple[float, float] | bool | None:
    """A key telling apart every ``path_step`` or ``object_radius`` that computes differently
    (the sign of a zero too); ``False`` for a value of another type, which is not cached."""
    if value is None:
        return None
    if type(value) is not float:
        return False
    return (value, math.copysign(1.0, value))


def _workspace_points(
    recipe: tuple[_Keyframe, ...],
    around: _Surroundings,
    spec: ArmSpec,
    path_step: float | None,
    object_radius: float | None,
) -> FloatArray:
    keyframes = _keyframe_points(recipe, around, spec)
    blocks: list[FloatArray] = []
    if object_radius is not None:
        ring = _RING * object_radius
        for centre in around.centres.values():
            if centre is not None:
                blocks.append(centre.reshape(1, 3))
                blocks.append(centre + ring)
    start = 0  # keyframes before ``start`` are in ``blocks`` already
    if path_step is not None:
        for k in range(1, len(keyframes)):
            previous = keyframes[k - 1]
            delta = keyframes[k] - previous
            # the Euclidean norm as numpy.linalg.norm computes it: sqrt of the dot product
            gaps = math.ceil(math.sqrt(float(delta.dot(delta))) / path_step)
            if gaps > 1:
                blocks.append(keyframes[start:k])
                fractions = np.arange(1, gaps, dtype=np.float64) / gaps  # of the way
                blocks.append(previous + delta * fractions[:, None])
                start = k
    if start < len(keyframes):
        blocks.append(keyframes[start:])
    if not blocks:
        return np.zeros((0, 3))
    return np.concatenate(blocks).astype(np.float64, copy=False).reshape(-1, 3)
