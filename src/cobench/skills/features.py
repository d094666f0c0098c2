"""Feature values of an arm and a world: what a keyframe records and what it commands.

Three kinds of feature (names from ``cobench.skills.model``):

- ``{arm}_joint_{k}``: joint ``k`` (1-based) of ``arm`` (rad, zero at the mechanical stop);
- ``{arm}_finger_{l|r}``: the opening of one finger (m). Our controllers report one opening for
  both fingers (``ArmController.gripper()``), so both features read that value, and a keyframe
  commands the mean of the finger values it has;
- ``tcp_from_{object}_{x|y|z}``: the tool centre point's world position minus the object's
  centre (m), which lets a keyframe follow an object that moved since training.

Objects are looked up through a ``World``: anything with ``object_position(name)``. The
simulator adapts its workbench to it (``cobench.sim.skill_world``); this module stays free of
any simulator, so the skills package runs on real arms and in tests alike.
"""

from __future__ import annotations

import enum
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from cobench.robot.controller import ArmController
from cobench.robot.kinematics import FloatArray
from cobench.robot.youbot import YOUBOT_ARM, ArmSpec
from cobench.skills.model import (
    Skill,
    SkillError,
    SkillState,
    finger_feature,
    joint_feature,
    relative_feature,
)

__all__ = [
    "AXES",
    "Feature",
    "FeatureKind",
    "World",
    "arm_features",
    "feature_arm",
    "gripper_target",
    "joint_target",
    "parse_feature",
    "parse_features",
    "read_arm_values",
    "read_keyframe",
    "relative_features",
    "relative_offset",
    "relative_values",
    "retarget",
    "state_reference",
]

AXES = ("x", "y", "z")
"""World axes of the object-relative features, in order."""

FINGER_SIDES = ("l", "r")

_RELATIVE = re.compile(r"^tcp_from_(?P<obj>.+)_(?P<axis>[xyz])$")
_JOINT = re.compile(r"^(?P<arm>.+)_joint_(?P<k>[1-9][0-9]*)$")
_FINGER = re.compile(r"^(?P<arm>.+)_finger_(?P<side>[lr])$")


@runtime_checkable
class World(Protocol):
    """Where named objects are (world frame, m)."""

    def object_position(self, name: str) -> npt.ArrayLike:
        """Centre of ``name``, shape ``(3,)``; ``KeyError`` if there is no such object."""
        ...


class FeatureKind(enum.Enum):
    """What a feature measures."""

    JOINT = "joint"
    """One arm joint's angle (rad)."""
    FINGER = "finger"
    """One finger's opening (m)."""
    RELATIVE = "relative"
    """One axis of the TCP's offset from an object's centre (m, world axes)."""


@dataclass(frozen=True, slots=True)
class Feature:
    """A parsed feature name."""

    name: str
    kind: FeatureKind
    arm: str | None = None
    """The arm of a joint or finger feature."""
    joint: int | None = None
    """0-based joint index of a joint feature (``left_arm_joint_1`` is 0)."""
    side: str | None = None
    """``l`` or ``r`` for a finger feature."""
    obj: str | None = None
    """The object of a relative feature."""
    axis: int | None = None
    """0, 1 or 2 (x, y, z) for a relative feature."""


def parse_feature(name: str, arm: ArmSpec = YOUBOT_ARM) -> Feature:
    """What ``name`` measures; ``SkillError`` listing the accepted forms if it is none of them."""
    if isinstance(name, str):
        if match := _RELATIVE.match(name):
            return Feature(
                name, FeatureKind.RELATIVE, obj=match["obj"], axis=AXES.index(match["axis"])
            )
        if (match := _JOINT.match(name)) and int(match["k"]) <= arm.dof:
            return Feature(name, FeatureKind.JOINT, arm=match["arm"], joint=int(match["k"]) - 1)
        if match := _FINGER.match(name):
            return Feature(name, FeatureKind.FINGER, arm=match["arm"], side=match["side"])
    raise SkillError(
        f"unknown feature {name!r}: expected {{arm}}_joint_1..{arm.dof}, {{arm}}_finger_l/r "
        "or tcp_from_{object}_x/y/z"
    )


def parse_features(names: Iterable[str], arm: ArmSpec = YOUBOT_ARM) -> tuple[Feature, ...]:
    """Every name parsed (``SkillError`` on the first unknown one)."""
    return tuple(parse_feature(n, arm) for n in names)


def feature_arm(features: Iterable[str], arm: ArmSpec = YOUBOT_ARM) -> str | None:
    """The one arm the joint and finger features belong to (``None`` if there are none);
    ``SkillError`` if they name several arms."""
    arms = sorted({f.arm for f in parse_features(features, arm) if f.arm is not None})
    if len(arms) > 1:
        raise SkillError(f"features belong to several arms {arms}; a skill drives one arm")
    return arms[0] if arms else None


def arm_features(arm: str, fingers: bool = True, spec: ArmSpec = YOUBOT_ARM) -> tuple[str, ...]:
    """The joint features of ``arm`` (``{arm}_joint_1..n``), then its two fingers if asked."""
    joints = tuple(joint_feature(arm, k) for k in range(1, spec.dof + 1))
    return joints + (tuple(finger_feature(arm, s) for s in FINGER_SIDES) if fingers else ())


def relative_features(obj: str) -> tuple[str, str, str]:
    """The three features of the TCP's offset from ``obj``: ``tcp_from_{obj}_x/y/z``."""
    x, y, z = (relative_feature(obj, a) for a in AXES)
    return x, y, z


def _vector3(value: npt.ArrayLike, what: str) -> FloatArray:
    v = np.asarray(value, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{what} must be a finite (x, y, z) in metres, got {value!r}")
    return v


def read_arm_values(
    features: Iterable[str], q: npt.ArrayLike, gripper: float, spec: ArmSpec = YOUBOT_ARM
) -> dict[str, float]:
    """Values of the joint and finger features among ``features`` for joint angles ``q`` and a
    per-finger opening ``gripper`` (both fingers read it). Relative features are skipped."""
    qv = np.asarray(q, dtype=np.float64)
    if qv.shape != (spec.dof,):
        raise ValueError(f"q must have {spec.dof} joint angles, got shape {qv.shape}")
    values: dict[str, float] = {}
    for feature in parse_features(features, spec):
        if feature.kind is FeatureKind.JOINT:
            assert feature.joint is not None
            values[feature.name] = float(qv[feature.joint])
        elif feature.kind is FeatureKind.FINGER:
            values[feature.name] = float(gripper)
    return values


def relative_values(
    obj: str, tcp: npt.ArrayLike, object_position: npt.ArrayLike
) -> dict[str, float]:
    """``tcp_from_{obj}_x/y/z``: the TCP minus the object's centre (world, m)."""
    offset = _vector3(tcp, "the TCP position") - _vector3(
        object_position, f"the position of {obj!r}"
    )
    return {name: float(v) for name, v in zip(relative_features(obj), offset, strict=True)}


def read_keyframe(
    features: Iterable[str],
    controller: ArmController,
    reference: str | None = None,
    world: World | None = None,
    end_effector: Callable[[], npt.ArrayLike] | None = None,
    spec: ArmSpec = YOUBOT_ARM,
) -> dict[str, float]:
    """The values a keyframe records now: the joint and finger features of ``features`` from
    ``controller``, plus, if ``reference`` is given, the TCP's offset from that object (its
    three ``tcp_from_{reference}_*`` features must be among ``features``; ``world`` says where
    the object is; ``end_effector`` where the TCP is, ``controller.end_effector_position`` by
    default)."""
    names = tuple(features)
    values = read_arm_values(names, controller.joint_positions(), controller.gripper(), spec)
    if reference is None:
        return values
    missing = [n for n in relative_features(reference) if n not in names]
    if missing:
        raise SkillError(
            f"reference {reference!r} needs the features {missing}, which the skill does not "
            f"track (features: {list(names)})"
        )
    if world is None:
        raise SkillError(f"reference {reference!r} needs a World to find the object in")
    tcp = (end_effector or controller.end_effector_position)()
    values.update(relative_values(reference, tcp, world.object_position(reference)))
    return values


def state_reference(skill: Skill, state: SkillState) -> str | None:
    """The object ``state`` was recorded relative to: ``extras["reference"]`` if the state has
    one (``None`` there means joints only), else the skill's default ``reference``; ``None``
    too when the state lacks that object's three relative values."""
    reference = state.extras.get("reference", skill.reference)
    if reference is None or not isinstance(reference, str):
        return None
    if not all(n in state.values for n in relative_features(reference)):
        return None
    return reference


def relative_offset(values: Mapping[str, float], obj: str) -> FloatArray | None:
    """The recorded TCP offset from ``obj`` (``None`` unless all three axes are present)."""
    names = relative_features(obj)
    if not all(n in values for n in names):
        return None
    return np.array([values[n] for n in names], dtype=np.float64)


def joint_target(
    values: Mapping[str, float], arm: str, current: npt.ArrayLike, spec: ArmSpec = YOUBOT_ARM
) -> FloatArray:
    """Joint angles a keyframe asks for: its ``{arm}_joint_k`` values, and ``current`` for the
    joints it does not record (a skill over a few joints leaves the others where they are;
    their reading is clipped into the limits, since a joint on its stop can read a hair past)."""
    q = np.array(current, dtype=np.float64)
    if q.shape != (spec.dof,):
        raise ValueError(f"current must have {spec.dof} joint angles, got shape {q.shape}")
    q = np.clip(q, np.array(spec.lower), np.array(spec.upper))
    for k in range(spec.dof):
        name = joint_feature(arm, k + 1)
        if name in values:
            q[k] = values[name]
    return q


def gripper_target(values: Mapping[str, float], arm: str) -> float | None:
    """The per-finger opening a keyframe asks for: the mean of its finger values (``None`` if
    it records no finger)."""
    found = [values[n] for n in (finger_feature(arm, s) for s in FINGER_SIDES) if n in values]
    return float(sum(found) / len(found)) if found else None


def retarget(skill: Skill, arm: str, spec: ArmSpec = YOUBOT_ARM) -> Skill:
    """The skill driving ``arm`` instead: joint and finger features renamed to ``arm``'s.

    Values, object-relative features, state ids and edges are unchanged, so a joint-space skill
    (such as ``rest``) plays the same on either arm; an object-relative one keeps its offsets
    and uses its joint values only as IK seeds. The recorded end-effector positions belong to
    the other arm's base, so they are dropped (``None``: unknown). Returns ``skill`` itself if
    it already drives ``arm`` or drives no arm.
    """
    if not arm or not isinstance(arm, str):
        raise ValueError(f"arm must be a non-empty name, got {arm!r}")
    source = feature_arm(skill.features, spec)
    if source is None or source == arm:
        return skill
    renames: dict[str, str] = {}
    for feature in parse_features(skill.features, spec):
        if feature.kind is FeatureKind.JOINT:
            assert feature.joint is not None
            renames[feature.name] = joint_feature(arm, feature.joint + 1)
        elif feature.kind is FeatureKind.FINGER:
            assert feature.side is not None
            renames[feature.name] = finger_feature(arm, feature.side)
    states = {
        sid: replace(
            state,
            values={renames.get(k, k): v for k, v in state.values.items()},
            end_effector=None,
        )
        for sid, state in skill.states.items()
    }
    return replace(skill, features=tuple(renames.get(f, f) for f in skill.features), states=states)
