"""The executive's rates, guards and pacing, checked when made."""

from __future__ import annotations

from dataclasses import dataclass, field

from cobench.planning.separation import SeparationParams
from cobench.validation import positive


@dataclass(frozen=True, slots=True)
class ExecutiveParams:
    """Rates, guards and pacing of the executive.

    Attributes:
        decision_period: seconds between planner decisions (20 Hz by default).
        stale_after: a hand stream silent this long (s) counts as stale (peer pause).
        pause_when_stale: whether a stale hand stream pauses the robot (peer mode).
        separation: the speed-and-separation monitor's parameters.
        resume_speed: the arm speed (m/s) assumed when deciding whether a stopped arm may
            move again.
        round_pause: instructor: seconds between one demonstration round and the next.
        turn_pause: instructor: seconds the arm waits at rest after showing the whole skill,
            for the student to take it up, before showing it again.
        approach_lift: instructor: a demonstration that starts from rest first goes this far
            (m) above its first keyframe, so it comes down onto it rather than sweeping
            through the objects next to it.
        retreat_clearance: an arm going back to rest (after yielding, after a lesson) moves
            only while the hand is at least this far (m) from it: beyond the conflict
            distance, so yielding never brings an arm close to the person it yielded to.
        speed: fraction of the joint speed limits skills play at.
        max_failures: a skill node that fails this often in a row is given up: its role is
            released and not claimed again for ``give_up_pause`` seconds.
        give_up_pause: see ``max_failures``.
    """

    decision_period: float = 0.05
    stale_after: float = 0.2
    pause_when_stale: bool = True
    separation: SeparationParams = field(default_factory=SeparationParams)
    resume_speed: float = 0.25
    round_pause: float = 1.0
    turn_pause: float = 3.0
    approach_lift: float = 0.08
    retreat_clearance: float = 0.12
    speed: float = 1.0
    max_failures: int = 2
    give_up_pause: float = 5.0

    def __post_init__(self) -> None:
        for name in (
            "decision_period",
            "stale_after",
            "resume_speed",
            "round_pause",
            "turn_pause",
            "approach_lift",
            "retreat_clearance",
            "give_up_pause",
            "speed",
        ):
            object.__setattr__(self, name, positive("ExecutiveParams", name, getattr(self, name)))
        if self.speed > 1:
            raise ValueError(f"ExecutiveParams.speed must be in (0, 1], got {self.speed!r}")
        failures = self.max_failures
        if isinstance(failures, bool) or not isinstance(failures, int) or failures < 1:
            raise ValueError(
                f"ExecutiveParams.max_failures must be an int >= 1, got {self.max_failures!r}"
            )
