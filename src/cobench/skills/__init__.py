"""Keyframe skills (paper §III-C, DESIGN.md §4): state graphs taught kinesthetically."""

from cobench.skills.model import (
    Skill,
    SkillError,
    SkillState,
    Transition,
    finger_feature,
    joint_feature,
    reinforce,
    relative_feature,
    staged_keyframes,
    state_id,
    with_states,
)

__all__ = [
    "Skill",
    "SkillError",
    "SkillState",
    "Transition",
    "finger_feature",
    "joint_feature",
    "reinforce",
    "relative_feature",
    "staged_keyframes",
    "state_id",
    "with_states",
]
