"""The instructor's approach to a demonstration: from rest to just above its first keyframe,
so the arm comes down onto it rather than sweeping through the objects next to it."""

from __future__ import annotations

from cobench.skills.features import state_reference
from cobench.skills.model import Skill, SkillState


def approach_skill(skill: Skill, lift: float) -> Skill | None:
    """A one-keyframe skill ``lift`` m above the first keyframe of ``skill``'s path, or
    ``None`` when that keyframe is not relative to an object (joint keyframes stay as
    taught)."""
    first = skill.state(skill.path()[0])
    reference = state_reference(skill, first)
    if reference is None:
        return None
    values = dict(first.values)
    values[f"tcp_from_{reference}_z"] += lift
    state = SkillState("approach", values)
    return Skill(
        name=f"{skill.name}/approach",
        features=skill.features,
        states={state.id: state},
        initiate_states=(state.id,),
        goal_states=(state.id,),
        reference=skill.reference,
    )
