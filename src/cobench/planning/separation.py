"""Speed and separation monitoring: stop an arm before the hand can reach it (ISO/TS 15066).

The protective separation distance is the distance the hand and the arm can close while the
system notices (``reaction_time``) and the arm brakes (``stop_time``), plus a margin::

    S = v_h · (T_r + T_s) + v_r · T_r + v_r · T_s / 2 + C

with ``v_h`` the hand's speed, ``v_r`` the arm's speed (braking at constant deceleration
covers ``v_r · T_s / 2``) and ``C`` the margin (intrusion distance and sensing uncertainty).
Below ``S`` the arm stops; it may move again once the separation has stayed at least
``S + resume_margin`` for ``resume_delay`` seconds, so it does not chatter at the boundary.

Pure: :class:`SeparationMonitor` holds one arm's state, and every update takes its time and
measurements explicitly and returns a :class:`SeparationVerdict` with the numbers compared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from cobench.validation import finite_at_least


@dataclass(frozen=True, slots=True)
class SeparationParams:
    """The monitor's timing and margins (ours; ISO/TS 15066 gives the form, not the numbers
    for a tabletop youBot).

    Attributes:
        margin: ``C`` (m): the separation kept even when nothing moves. Default 0.03 m.
        reaction_time: ``T_r`` (s): hand sample to stop command (tracking, planning, bus).
        stop_time: ``T_s`` (s): how long the arm takes to brake.
        resume_margin: extra separation (m) needed before moving again.
        resume_delay: seconds the separation must stay clear before moving again.
    """

    margin: float = 0.03
    reaction_time: float = 0.1
    stop_time: float = 0.1
    resume_margin: float = 0.03
    resume_delay: float = 0.3

    def __post_init__(self) -> None:
        for name in ("margin", "reaction_time", "stop_time", "resume_margin", "resume_delay"):
            value = finite_at_least("SeparationParams", name, getattr(self, name), 0.0)
            object.__setattr__(self, name, value)

    def protective_distance(self, hand_speed: float, arm_speed: float) -> float:
        """``S`` (m) for a hand at ``hand_speed`` and an arm at ``arm_speed`` (m/s)."""
        v_h, v_r = abs(float(hand_speed)), abs(float(arm_speed))
        return (
            v_h * (self.reaction_time + self.stop_time)
            + v_r * self.reaction_time
            + v_r * self.stop_time / 2
            + self.margin
        )


class Clearance(StrEnum):
    """Whether the monitored arm may move."""

    CLEAR = "clear"
    """The separation is enough: the arm may move."""
    STOPPED = "stopped"
    """The hand came too close: the arm must stay stopped."""


@dataclass(frozen=True, slots=True)
class SeparationVerdict:
    """One update's outcome and the numbers behind it.

    Attributes:
        clearance: the state after this update.
        changed: whether this update changed it (a stop or a release).
        separation: the measured hand-to-arm distance (m).
        required: the distance it was compared with (m): ``S``, plus ``resume_margin`` while
            stopped.
        t: the update's time.
    """

    clearance: Clearance
    changed: bool
    separation: float
    required: float
    t: float

    @property
    def stop(self) -> bool:
        """True while the arm must stay stopped."""
        return self.clearance is Clearance.STOPPED


class SeparationMonitor:
    """One arm's speed-and-separation state: stops below ``S``, releases after it clears."""

    def __init__(self, params: SeparationParams | None = None) -> None:
        self.params = SeparationParams() if params is None else params
        self._clearance = Clearance.CLEAR
        self._clear_since: float | None = None
        self._t = -math.inf

    @property
    def clearance(self) -> Clearance:
        """The current state."""
        return self._clearance

    def update(
        self, t: float, separation: float, hand_speed: float, arm_speed: float
    ) -> SeparationVerdict:
        """Compare ``separation`` (m) with the protective distance at time ``t``.

        ``arm_speed`` is the speed the arm moves (or, while stopped, would move) at; an
        unknown separation (no hand seen) is ``inf``, a negative one means contact, and a NaN
        one counts as contact; an unknown (NaN) speed makes the protective distance infinite.
        Either way the arm stops.
        """
        t = float(t)
        if not math.isfinite(t) or t < self._t:
            raise ValueError(f"t must be finite and not go backwards, got {t!r} after {self._t!r}")
        if math.isnan(separation):  # a reading nobody can trust: assume contact
            separation = 0.0
        self._t = t
        required = self.params.protective_distance(hand_speed, arm_speed)
        if math.isnan(required):  # a speed nobody knows: assume the worst
            required = math.inf
        before = self._clearance
        if before is Clearance.CLEAR:
            if separation < required:
                self._clearance, self._clear_since = Clearance.STOPPED, None
        else:
            required += self.params.resume_margin
            if separation < required:
                self._clear_since = None
            elif self._clear_since is None:
                self._clear_since = t
            if self._clear_since is not None and t - self._clear_since >= self.params.resume_delay:
                self._clearance, self._clear_since = Clearance.CLEAR, None
        return SeparationVerdict(
            self._clearance, self._clearance is not before, float(separation), required, t
        )
