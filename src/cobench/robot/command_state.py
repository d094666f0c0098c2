"""What an arm has been commanded, apart from where it is: the state a controller keeps.

A simulated arm (``cobench.sim.arm.SimArmController``) plays each joint command as a straight
line in joint space timed by a minimum-jerk profile, and moves its fingers towards the gripper
target at the gripper's speed. That bookkeeping is :class:`CommandState`: pure, with explicit
time, so that a controller in another process (``cobench.runtime.distributed``) can hold an
exact copy of it, answer ``is_moving`` and take commands exactly as the simulated arm would,
and send it back (``to_dict``/``from_dict`` round-trip every float exactly through JSON).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from cobench.robot.youbot import YOUBOT_ARM, ArmSpec

FloatArray = NDArray[np.float64]
Time = TypeVar("Time", float, FloatArray)

PEAK_SPEED_RATIO = 1.875
"""Peak over mean speed of a minimum-jerk profile (15/8)."""

SPEED_MARGIN = 0.85
"""Fraction of each joint's velocity limit the trajectory may use (tracking overshoots)."""


@dataclass(slots=True, eq=False)
class CommandState:
    """The current trajectory ``(t0, start, target, duration)`` and the gripper's command.

    Attributes:
        t0: when the trajectory began (s).
        start: joint angles it began from (rad, (5,)).
        target: joint angles it ends at.
        duration: seconds it takes (after stretching to the speed limits; 0: hold).
        gripper_target: commanded opening of each finger (m).
        finger_setpoint: where the fingers are being driven now (m): it travels towards
            ``gripper_target`` at the gripper's speed.
    """

    t0: float
    start: FloatArray
    target: FloatArray
    duration: float
    gripper_target: float
    finger_setpoint: float

    @classmethod
    def holding(cls, t: float, q: FloatArray, gripper: float) -> CommandState:
        """Holding ``q`` with the fingers at ``gripper`` from time ``t``."""
        q = np.array(q, dtype=np.float64)
        return cls(float(t), q, q.copy(), 0.0, float(gripper), float(gripper))

    def reference(self, t: float) -> tuple[FloatArray, FloatArray]:
        """Position and velocity of the trajectory at time ``t``."""
        if self.duration <= 0 or t >= self.t0 + self.duration:
            return self.target, np.zeros_like(self.target)
        s, ds = self.profile(t)
        delta = self.target - self.start
        return self.start + s * delta, ds * delta

    def profile(self, t: Time) -> tuple[Time, Time]:
        """While the trajectory plays (``t0 <= t < t0 + duration``): the fraction ``s`` of the
        way from start to target at time ``t`` and its rate ``ds`` (1/s), of the minimum-jerk
        profile. The position is then ``start + s * (target - start)`` and the velocity
        ``ds * (target - start)``. ``t`` may be an array of times: each element then takes
        the very operations a float would."""
        tau = (t - self.t0) / self.duration
        s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / self.duration
        return s, ds

    def setpoint(self, t: float) -> FloatArray:
        """Where the trajectory wants the joints at time ``t``."""
        return self.reference(t)[0]

    def command_joints(
        self, t: float, target: FloatArray, duration: float, arm: ArmSpec = YOUBOT_ARM
    ) -> None:
        """From time ``t``, go from the current setpoint to ``target`` (validated) over at
        least ``duration`` s, stretched so no joint's peak speed exceeds ``SPEED_MARGIN`` of
        its limit."""
        start = self.setpoint(t)
        limits = np.asarray(arm.velocity) * SPEED_MARGIN
        least = float(np.max(np.abs(target - start) * PEAK_SPEED_RATIO / limits))
        self.t0, self.start, self.target = float(t), start, np.array(target, dtype=np.float64)
        self.duration = max(float(duration), least)

    def hold(self, t: float, q: FloatArray, gripper: float) -> None:
        """Stop: hold ``q`` from time ``t``, the fingers where they are (``gripper``)."""
        q = np.array(q, dtype=np.float64)
        self.t0, self.start, self.target, self.duration = float(t), q, q.copy(), 0.0
        self.gripper_target = self.finger_setpoint = float(gripper)

    def is_commanded(self, t: float) -> bool:
        """Whether a trajectory is playing at ``t`` or the fingers are still travelling."""
        if t < self.t0 + self.duration:
            return True
        return self.finger_setpoint != self.gripper_target

    def advance_fingers(self, step: float) -> None:
        """Move the finger setpoint up to ``step`` m towards the gripper target."""
        gap = self.gripper_target - self.finger_setpoint
        if abs(gap) <= step:
            self.finger_setpoint = self.gripper_target
        else:
            self.finger_setpoint += math.copysign(step, gap)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form; ``from_dict`` gives back the same floats."""
        return {
            "t0": self.t0,
            "start": self.start.tolist(),
            "target": self.target.tolist(),
            "duration": self.duration,
            "gripper_target": self.gripper_target,
            "finger_setpoint": self.finger_setpoint,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CommandState:
        """Inverse of ``to_dict``; ``ValueError`` naming a missing or malformed field."""
        try:
            start = np.array(data["start"], dtype=np.float64)
            target = np.array(data["target"], dtype=np.float64)
            state = cls(
                float(data["t0"]),
                start,
                target,
                float(data["duration"]),
                float(data["gripper_target"]),
                float(data["finger_setpoint"]),
            )
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(
                f"an arm command state needs t0, start, target, duration, gripper_target and "
                f"finger_setpoint as numbers: {error!r}"
            ) from None
        if start.shape != target.shape or start.ndim != 1:
            raise ValueError(
                f"an arm command state's start and target must be joint vectors of one shape, "
                f"got {start.shape} and {target.shape}"
            )
        values = (state.t0, state.duration, state.gripper_target, state.finger_setpoint)
        if not (np.isfinite(start).all() and np.isfinite(target).all()) or not all(
            math.isfinite(v) for v in values
        ):
            raise ValueError("an arm command state must hold finite numbers only")
        return state
