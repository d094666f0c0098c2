"""What a demonstration on the training page tracks: the features an arm offers, and checking
the features and the reference object a ``/training/start`` request chose.

A block's offset features (``tcp_from_<block>_x``, ``_y``, ``_z``) come in threes; the
reference object (the default object of each keyframe) must be one whose offsets are tracked.
Merging into a skill already in the library keeps that skill's features.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from cobench.robot.youbot import YOUBOT_ARM
from cobench.runtime.training.messages import RequestError
from cobench.runtime.training.names import FEATURES
from cobench.runtime.training.session import trackable_features
from cobench.scene import layout
from cobench.skills.features import arm_features, relative_features
from cobench.skills.model import Skill

__all__ = ["available_features", "chosen_features", "chosen_reference", "feature_menu"]


def available_features(arm: str) -> dict[str, Any]:
    """What a skill on ``arm`` can track: its joints, its fingers, the TCP from each block."""
    joints = arm_features(arm, fingers=False)
    fingers = tuple(f for f in arm_features(arm) if f not in joints)
    return {
        "joint": list(joints),
        "finger": list(fingers),
        "relative": {obj: list(relative_features(obj)) for obj in layout.BLOCK_NAMES},
        "default": [*joints, *fingers],
    }


def feature_menu() -> dict[str, Any]:
    """The ``/training/features`` reply: each arm's features, the objects, the joint limits."""
    return {
        "arms": {arm: available_features(arm) for arm in layout.ARM_NAMES},
        "objects": list(layout.BLOCK_NAMES),
        "limits": [
            {"name": j.name, "lower": j.lower, "upper": j.upper, "velocity": j.velocity}
            for j in YOUBOT_ARM.joints
        ],
        "finger_max": YOUBOT_ARM.finger_max,
    }


def chosen_features(
    request: Mapping[str, Any], arm: str, existing: Skill | None
) -> tuple[str, ...]:
    """The features ``request`` asks to track on ``arm`` (by default the arm's joints and
    fingers, or ``existing``'s features); ``RequestError`` if they are not a valid choice."""
    if "features" not in request:
        if existing is not None:
            return existing.features
        return tuple(available_features(arm)["default"])
    raw = request["features"]
    if not isinstance(raw, list) or not all(isinstance(f, str) for f in raw):
        raise RequestError(f"features must be a list of feature names, got {raw!r}")
    if not raw:
        raise RequestError(f"choose at least one feature to track (see {FEATURES})")
    allowed = list(trackable_features(arm))
    unknown = [f for f in raw if f not in allowed]
    if unknown:
        raise RequestError(
            f"unknown feature(s) {unknown} for {arm}; the features it can track are {allowed}"
        )
    repeated = sorted({f for f in raw if raw.count(f) > 1})
    if repeated:
        raise RequestError(f"features listed more than once: {repeated}")
    if existing is not None and set(raw) != set(existing.features):
        raise RequestError(
            f"skill {existing.name!r} is already in the library and tracks "
            f"{list(existing.features)}; a new demonstration must track the same features "
            "(or choose another name)"
        )
    return tuple(raw)


def chosen_reference(
    request: Mapping[str, Any], features: Sequence[str], existing: Skill | None
) -> str | None:
    """The reference object ``request`` asks for (by default ``existing``'s, or the one
    block whose offsets ``features`` track); ``RequestError`` if it is not a valid choice."""
    tracked = _tracked_objects(features)
    if "reference" not in request:
        if existing is not None:
            return existing.reference
        if len(tracked) > 1:
            raise RequestError(
                f"the features track offsets from {tracked}: give reference, one of them "
                "(the default object of each keyframe) or null (joints only)"
            )
        return tracked[0] if tracked else None
    reference = request["reference"]
    if reference is None or reference in tracked:
        return reference if reference is None else str(reference)
    raise RequestError(
        f"reference must be null or an object whose offsets are tracked ({tracked}), got "
        f"{reference!r}"
    )


def _tracked_objects(features: Sequence[str]) -> list[str]:
    """Blocks whose three ``tcp_from_<block>_*`` features are all among ``features``;
    ``RequestError`` if a block has only some of them."""
    tracked = []
    for obj in layout.BLOCK_NAMES:
        names = relative_features(obj)
        present = [n for n in names if n in features]
        if present and len(present) < 3:
            missing = [n for n in names if n not in features]
            raise RequestError(
                f"the offsets from {obj} come in threes (x, y, z): add {missing} or remove "
                f"{present}"
            )
        if present:
            tracked.append(obj)
    return tracked
