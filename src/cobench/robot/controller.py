"""The arm controller boundary (one Protocol for simulated and real arms) and its fake.

Every implementation validates commands with ``validate_joint_command`` and
``validate_gripper_command`` before acting, so a bad command raises ``ValueError`` and sends
nothing. Joint motions never exceed the joint speed limits: a command whose ``duration`` is
too short for them is stretched to ``max_joint_speed_duration`` (``duration = 0`` means "as
fast as allowed"). ``cobench.robot.conformance.check_controller`` checks an implementation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from cobench.robot.kinematics import FloatArray, check_joint_vector, end_effector_position
from cobench.robot.youbot import YOUBOT_ARM, ArmSpec

__all__ = [
    "ArmController",
    "FakeArmController",
    "GripperCommand",
    "JointCommand",
    "StopCommand",
    "max_joint_speed_duration",
    "validate_gripper_command",
    "validate_joint_command",
]


@runtime_checkable
class ArmController(Protocol):
    """One arm with its gripper: read the state, command motions. Units: rad, m, s."""

    def joint_positions(self) -> FloatArray:
        """Current joint angles, shape ``(5,)``."""
        ...

    def gripper(self) -> float:
        """Current opening of each finger (m), 0 (closed) to ``finger_max``."""
        ...

    def command_joints(self, q: npt.ArrayLike, duration: float) -> None:
        """Move to ``q`` along a straight line in joint space, over at least ``duration`` s."""
        ...

    def command_gripper(self, width: float) -> None:
        """Move each finger to ``width`` (m)."""
        ...

    def stop(self) -> None:
        """Halt the arm and the gripper where they are."""
        ...

    def is_moving(self) -> bool:
        """Whether a joint or gripper motion is still under way."""
        ...

    def end_effector_position(self) -> FloatArray:
        """Tool centre point in the world frame (m), shape ``(3,)``."""
        ...


def validate_joint_command(
    q: npt.ArrayLike, duration: float, arm: ArmSpec = YOUBOT_ARM
) -> tuple[FloatArray, float]:
    """The command as ``(q, duration)`` floats; ValueError, naming the joint, if it is invalid.

    ``q`` must have one finite angle per joint, each within its limits; ``duration`` must be
    finite and not negative.
    """
    qv = check_joint_vector(q, arm)
    for joint, value in zip(arm.joints, qv, strict=True):
        if not joint.contains(float(value)):
            raise ValueError(
                f"{joint.name} = {value:.6g} rad is outside its limits "
                f"[{joint.lower:g}, {joint.upper:g}] rad"
            )
    try:
        seconds = float(duration)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"duration must be a number of seconds, got {duration!r}") from exc
    if not (np.isfinite(seconds) and seconds >= 0.0):
        raise ValueError(f"duration must be finite and >= 0 s, got {duration!r}")
    return qv, seconds


def validate_gripper_command(width: float, arm: ArmSpec = YOUBOT_ARM) -> float:
    """The finger opening as a float; ValueError unless finite and in ``[0, finger_max]``."""
    try:
        value = float(width)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"gripper width must be a number of metres, got {width!r}") from exc
    if not (np.isfinite(value) and 0.0 <= value <= arm.finger_max):
        raise ValueError(
            f"gripper width (opening per finger) = {width!r} m is outside [0, {arm.finger_max:g}] m"
        )
    return value


def max_joint_speed_duration(
    q_from: npt.ArrayLike, q_to: npt.ArrayLike, arm: ArmSpec = YOUBOT_ARM
) -> float:
    """The shortest duration (s) of a straight joint-space move that keeps every joint within
    its speed limit."""
    a = check_joint_vector(q_from, arm, "q_from")
    b = check_joint_vector(q_to, arm, "q_to")
    return float(np.max(np.abs(b - a) / np.asarray(arm.velocity)))


@dataclass(frozen=True, eq=False)
class JointCommand:
    """A joint motion as sent (``duration`` as asked; ``effective`` after speed limits)."""

    time: float
    q: FloatArray
    duration: float
    effective: float


@dataclass(frozen=True)
class GripperCommand:
    """A gripper motion as sent."""

    time: float
    width: float


@dataclass(frozen=True)
class StopCommand:
    """A stop as sent."""

    time: float


Command = JointCommand | GripperCommand | StopCommand


class FakeArmController:
    """An ideal arm for tests: moves exactly along the commanded line, in explicit time.

    Time only passes through ``advance(dt)``. Joints interpolate linearly from where they
    were when commanded to the target over the (speed-limited) duration; the fingers move at
    ``arm.finger_velocity``. Every accepted command is appended to ``commands``.
    """

    def __init__(
        self,
        arm: ArmSpec = YOUBOT_ARM,
        q0: npt.ArrayLike | None = None,
        base: npt.ArrayLike | None = None,
        gripper0: float = 0.0,
    ) -> None:
        self.arm = arm
        start = np.array(arm.candle) if q0 is None else q0
        self._q, _ = validate_joint_command(start, 0.0, arm)
        self._gripper = validate_gripper_command(gripper0, arm)
        self.base = np.eye(4) if base is None else np.array(base, dtype=float)
        if self.base.shape != (4, 4) or not np.all(np.isfinite(self.base)):
            raise ValueError(f"base must be a finite 4x4 transform, got {base!r}")
        self.time = 0.0
        self.commands: list[Command] = []
        self._from = self._q.copy()
        self._to = self._q.copy()
        self._start = 0.0
        self._duration = 0.0
        self._gripper_target = self._gripper

    # State ------------------------------------------------------------------------------
    def joint_positions(self) -> FloatArray:
        return self._q.copy()

    def gripper(self) -> float:
        return self._gripper

    def is_moving(self) -> bool:
        arm_moving = self.time < self._start + self._duration or np.any(self._q != self._to)
        return bool(arm_moving or self._gripper != self._gripper_target)

    def end_effector_position(self) -> FloatArray:
        return end_effector_position(self._q, self.arm, self.base)

    # Commands ---------------------------------------------------------------------------
    def command_joints(self, q: npt.ArrayLike, duration: float) -> None:
        target, seconds = validate_joint_command(q, duration, self.arm)
        effective = max(seconds, max_joint_speed_duration(self._q, target, self.arm))
        self.commands.append(JointCommand(self.time, target.copy(), seconds, effective))
        self._from, self._to = self._q.copy(), target
        self._start, self._duration = self.time, effective
        if effective == 0.0:
            self._q = target.copy()

    def command_gripper(self, width: float) -> None:
        value = validate_gripper_command(width, self.arm)
        self.commands.append(GripperCommand(self.time, value))
        self._gripper_target = value

    def stop(self) -> None:
        self.commands.append(StopCommand(self.time))
        self._from = self._to = self._q.copy()
        self._duration = 0.0
        self._gripper_target = self._gripper

    # Time -------------------------------------------------------------------------------
    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds pass (``dt >= 0``)."""
        if not (np.isfinite(dt) and dt >= 0.0):
            raise ValueError(f"dt must be finite and >= 0 s, got {dt!r}")
        self.time += dt
        if self._duration > 0.0:
            s = min(1.0, (self.time - self._start) / self._duration)
            self._q = self._to.copy() if s >= 1.0 else self._from + s * (self._to - self._from)
        step = self.arm.finger_velocity * dt
        delta = self._gripper_target - self._gripper
        self._gripper = (
            self._gripper_target
            if abs(delta) <= step
            else self._gripper + math.copysign(step, delta)
        )
