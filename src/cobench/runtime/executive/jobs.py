"""What an arm is doing for the executive: one execution of a skill, and what it is for."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from cobench.skills.executor import SkillExecutor


class Work(StrEnum):
    """What an arm's execution is for."""

    TASK = "task"
    """A skill node of the task: completed in the tree when done and confirmed."""
    DEMO = "demo"
    """An instructor's staged demonstration round."""
    RETREAT = "retreat"
    """Back to the rest pose, out of the way."""
    APPROACH = "approach"
    """From rest to above a demonstration's first keyframe, so it is reached from above."""


@dataclass(slots=True)
class Job:
    """One arm's execution: what it is for, the skill node it serves (``None``: none), the
    executor playing it and, for a demonstration, its round."""

    work: Work
    node: str | None
    executor: SkillExecutor
    round: int = 0
