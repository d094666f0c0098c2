"""A decision with everything that went into it (docs/design.md §5: "returned with its inputs")."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from cobench.planning.modes import Action, Mode
from cobench.planning.params import PlannerParams
from cobench.planning.scoring import CandidateScore

THRESHOLDS: Mapping[Mode, tuple[str, ...]] = {
    Mode.STUDENT: ("min_force",),
    Mode.PEER: ("abort_threshold", "halt_threshold"),
    Mode.INSTRUCTOR: ("trigger_threshold",),
}
"""The parameters each mode compares scores against."""


@dataclass(frozen=True, slots=True)
class Decision:
    """What the planner decided, why, and from which numbers.

    Attributes:
        action: what to do (see :class:`Action` for what each asks of the executive).
        role: the role acted on (claimed, continued, switched to, halted...), or ``None``.
        skill: the skill node acted on (started, taught, completed), or ``None``.
        scores: role id -> :class:`CandidateScore`, in tree order: every candidate scored
            (student, peer) or the lesson (instructor).
        reason: one sentence saying why, with the numbers compared.
        t: the observation's time.
        mode: the planner's mode.
        agent: the deciding agent.
        params: the parameters used; :attr:`thresholds` picks the ones this mode compares.
    """

    action: Action
    role: str | None
    skill: str | None
    scores: Mapping[str, CandidateScore]
    reason: str
    t: float
    mode: Mode
    agent: str
    params: PlannerParams

    @property
    def thresholds(self) -> dict[str, float]:
        """The thresholds this decision's mode compares against, by parameter name."""
        return {name: getattr(self.params, name) for name in THRESHOLDS[self.mode]}

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form for the UI, the log and replay."""
        return {
            "action": self.action.value,
            "role": self.role,
            "skill": self.skill,
            "scores": {role: score.to_dict() for role, score in self.scores.items()},
            "reason": self.reason,
            "t": self.t,
            "mode": self.mode.value,
            "agent": self.agent,
            "thresholds": self.thresholds,
            "aggregation": self.params.aggregation,
            "lookahead": self.params.lookahead,
        }
