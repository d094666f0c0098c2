"""Confirmed executions written back into the skill library (paper §III-C: "as skills are
executed, more densely populated paths are created").

A :class:`SkillReinforcer` reads the executive's events. Each ``skill_done`` whose goal the
world confirmed (``goal_confirmed`` is ``True``) counts one execution of that node's skill
along the path it played (``skill.path()``) into the library, under the skill's name
(:meth:`cobench.skills.library.SkillLibrary.reinforce`). A skill done without a world check
(``None``) or one whose goal did not hold is not counted. The skill a node plays may be
retargeted to another arm; retargeting keeps state ids and edges, so its path is a path of
the stored skill too.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from cobench.runtime.executive.plans import NodePlan
from cobench.runtime.executive.ports import Event
from cobench.skills.library import SkillLibrary, shipped_library
from cobench.skills.model import Skill

__all__ = ["SkillReinforcer"]


class SkillReinforcer:
    """Counts the confirmed executions among an executive's events into ``library``.

    Args:
        library: the (writable) library the counts go to, e.g. the user's.
        plans: per skill node, the skill it plays (the executive's plans).
        source: where a skill the library does not have yet is copied from before its first
            count (default: the shipped skills).
    """

    def __init__(
        self,
        library: SkillLibrary,
        plans: Mapping[str, NodePlan],
        *,
        source: SkillLibrary | None = None,
    ) -> None:
        if library.read_only:
            raise PermissionError(
                f"cannot reinforce skills in {library!r}: it is read-only; give a user "
                f"library (cobench.skills.library.default_library() or SkillLibrary(folder))"
            )
        self.library = library
        self.plans = dict(plans)
        self.source = shipped_library() if source is None else source

    def observe(self, events: Iterable[Event]) -> list[Skill]:
        """Count the confirmed executions among ``events``; the skills as stored, in order.

        Pass each event once (what ``tick`` returns): an event passed twice counts twice.
        Events of other types are ignored.

        Raises:
            ValueError: a confirmed ``skill_done`` names a node without a plan, or its
                skill's path is not a route of the library's skill of that name (a
                different skill was saved under it). The events before it are counted.
            PermissionError, OSError: the library cannot be written.
        """
        stored: list[Skill] = []
        for event in events:
            if event.get("type") != "skill_done" or event.get("goal_confirmed") is not True:
                continue
            node = event.get("node")
            plan = self.plans.get(node) if isinstance(node, str) else None
            if plan is None:
                raise ValueError(
                    f"skill_done for node {node!r}, which has no plan "
                    f"(the plans are for {sorted(self.plans)})"
                )
            skill = plan.skill
            stored.append(self.library.reinforce(skill.name, skill.path(), source=self.source))
        return stored
