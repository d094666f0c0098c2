"""Planner parameters (docs/design.md §5): thresholds per mode, how keyframe forces aggregate."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

TriggerReading = Literal["max", "goal"]
"""Where the instructor reads the student's force on the lesson: the strongest over every
position given for it (``"max"``, default: the lesson's workspace, so a student at the block
counts from whichever side they came), or at its goal keyframe alone (``"goal"``)."""

Aggregation = Literal["max", "mean"]
"""How the forces at a candidate's keyframes become its score: the strongest (``"max"``,
default: one keyframe in the hand's path is enough to matter) or their mean (``"mean"``: how
much of the candidate's path is covered)."""


def _is_real(value: object) -> bool:
    """A finite int or float (numpy scalars included), but not a bool."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        return False
    return math.isfinite(value)


def _check_range(name: str, value: object, low: float, high: float, *, open_low: bool) -> None:
    inside = _is_real(value) and (
        (low < value <= high) if open_low else (low <= value <= high)  # type: ignore[operator]
    )
    if not inside:
        bracket = "(" if open_low else "["
        raise ValueError(
            f"PlannerParams.{name} must be a finite number in {bracket}{low}, {high}], "
            f"got {value!r}"
        )


@dataclass(frozen=True, slots=True)
class PlannerParams:
    """Thresholds and scoring options of :class:`cobench.planning.RolePlanner`.

    Forces are in [0, 1] (docs/design.md §2), so every threshold lives on that scale. Defaults are
    ours (the paper gives no numbers): a cue counts when a keyframe lies well inside the hand's
    ellipse, not at its rim.

    Attributes:
        min_force: student: act only when the best candidate's score is at least this; in
            (0, 1]. Default 0.2: the keyframe lies within 80 % of the ellipse's radius
            (linear falloff), so a passing hand at the rim does not count as a cue.
        abort_threshold: peer: while holding a role, abort and switch when an unclaimed role's
            desirability beats the held one's by *more* than this; in [0, 1] (1 never
            aborts). Default 0.3: a clear difference, so noise does not flip roles.
        halt_threshold: peer: with no unclaimed role, halt when the held role's desirability
            (``-force``) is below this and resume when it is back at or above it; in [-1, 0].
            Default -0.5: halt while the other agents' force on the role's next keyframes
            exceeds 0.5.
        trigger_threshold: instructor: the student's force on the lesson (see
            ``trigger_reading``) that counts as taking the skill up; in (0, 1]. Default 0.5:
            the hand's ellipse covers the point at half its radius or closer.
        trigger_reading: instructor: ``"max"`` (default) or ``"goal"`` (see
            :data:`TriggerReading`).
        aggregation: ``"max"`` (default) or ``"mean"`` over the keyframes of a candidate's
            next skills (see :data:`Aggregation`).
        lookahead: how many next unfinished skills of a role are scored (>= 1). Default 1:
            the skill the agent would run now, as in the paper.
    """

    min_force: float = 0.2
    abort_threshold: float = 0.3
    halt_threshold: float = -0.5
    trigger_threshold: float = 0.5
    trigger_reading: TriggerReading = "max"
    aggregation: Aggregation = "max"
    lookahead: int = 1

    def __post_init__(self) -> None:
        _check_range("min_force", self.min_force, 0.0, 1.0, open_low=True)
        _check_range("abort_threshold", self.abort_threshold, 0.0, 1.0, open_low=False)
        _check_range("halt_threshold", self.halt_threshold, -1.0, 0.0, open_low=False)
        _check_range("trigger_threshold", self.trigger_threshold, 0.0, 1.0, open_low=True)
        if self.trigger_reading not in get_args(TriggerReading):
            raise ValueError(
                f"PlannerParams.trigger_reading must be one of {get_args(TriggerReading)}, "
                f"got {self.trigger_reading!r}"
            )
        if self.aggregation not in get_args(Aggregation):
            raise ValueError(
                f"PlannerParams.aggregation must be one of {get_args(Aggregation)}, "
                f"got {self.aggregation!r}"
            )
        lookahead = self.lookahead
        if isinstance(lookahead, bool) or not isinstance(lookahead, int | np.integer):
            raise ValueError(f"PlannerParams.lookahead must be an int >= 1, got {lookahead!r}")
        if lookahead < 1:
            raise ValueError(f"PlannerParams.lookahead must be an int >= 1, got {lookahead!r}")
        for name in ("min_force", "abort_threshold", "halt_threshold", "trigger_threshold"):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "lookahead", int(lookahead))
