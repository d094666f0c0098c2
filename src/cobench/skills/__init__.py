"""Keyframe skills (paper §III-C, docs/design.md §4): state graphs taught kinesthetically."""

from cobench.skills.library import SkillLibrary, load_skill, shipped_library
from cobench.skills.model import (
    Skill,
    SkillError,
    SkillState,
    Transition,
    finger_feature,
    joint_feature,
    reinforce,
    relative_feature,
    stage_count,
    staged_keyframes,
    state_id,
    with_states,
)
from cobench.skills.shl import export_shl, import_shl
from cobench.skills.visits import count_execution

__all__ = [
    "Skill",
    "SkillError",
    "SkillLibrary",
    "SkillState",
    "Transition",
    "count_execution",
    "export_shl",
    "finger_feature",
    "import_shl",
    "joint_feature",
    "load_skill",
    "reinforce",
    "relative_feature",
    "shipped_library",
    "stage_count",
    "staged_keyframes",
    "state_id",
    "with_states",
]
