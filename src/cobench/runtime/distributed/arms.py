"""An arm of another process's simulator behind the ``ArmController`` interface.

A distributed executive (``cobench node executive``) drives arms that the simulator node
steps. At every tick the simulator sends each arm's measured state and its
:class:`~cobench.robot.command_state.CommandState` (what it has been commanded); the
executive's :class:`RemoteArm` answers reads from them and takes commands exactly as the
simulated arm would (the same bookkeeping, the same floats), and its command state goes back
with the tick's reply, for the simulator to play from then on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.robot.command_state import CommandState
from cobench.robot.controller import validate_gripper_command, validate_joint_command
from cobench.robot.youbot import YOUBOT_ARM, ArmSpec

FloatArray = NDArray[np.float64]


class ArmState(msgspec.Struct, frozen=True):
    """One arm at one tick, as the simulator measures it.

    Attributes:
        q: joint angles (rad).
        gripper: opening of each finger (m).
        settling: whether a joint or finger still moves faster than its settled speed.
        tcp: the tool centre point in the world (m).
        command: the arm's ``CommandState.to_dict()``.
        now: the arm controller's own time (s): the simulator's unrounded time, which
            commands are timed from (the tick's ``t`` is the same time at stamp resolution).
    """

    q: list[float]
    gripper: float
    settling: bool
    tcp: list[float]
    command: dict[str, Any]
    now: float


@dataclass(frozen=True, slots=True)
class Reading:
    """An :class:`ArmState` checked and parsed (:meth:`RemoteArm.read`)."""

    now: float
    q: FloatArray
    gripper: float
    settling: bool
    tcp: FloatArray
    command: CommandState


class RemoteArm:
    """``ArmController`` of an arm stepped elsewhere, synchronised once a tick (:meth:`sync`).

    Args:
        name: the arm's name (for messages).
        arm: its kinematic and speed limits.
    """

    def __init__(self, name: str, arm: ArmSpec = YOUBOT_ARM) -> None:
        self.name = name
        self.arm = arm
        self._now = 0.0
        self._q = np.zeros(len(arm.joints))
        self._gripper = 0.0
        self._settling = False
        self._tcp = np.zeros(3)
        self.command = CommandState.holding(0.0, self._q, 0.0)
        """What the arm has been commanded: sent back to the simulator after each tick."""
        self.synced = False
        """Whether a state has arrived yet."""

    def sync(self, state: ArmState) -> None:
        """Take the simulator's measurement and command state; ``ValueError`` if the state
        is malformed (then nothing changes)."""
        self.take(self.read(state))

    def read(self, state: ArmState) -> Reading:
        """``state`` checked and parsed, changing nothing (``ValueError`` if malformed): a
        host checks every arm of a tick before it takes any (:meth:`take`)."""
        q = np.array(state.q, dtype=np.float64)
        if q.shape != self._q.shape or not np.isfinite(q).all():
            raise ValueError(
                f"arm {self.name}: expected {self._q.shape[0]} finite joint angles, got {state.q!r}"
            )
        tcp = np.array(state.tcp, dtype=np.float64)
        if tcp.shape != (3,) or not np.isfinite(tcp).all():
            raise ValueError(f"arm {self.name}: expected a finite 3D TCP, got {state.tcp!r}")
        command = CommandState.from_dict(state.command)
        if not np.isfinite(state.now):
            raise ValueError(f"arm {self.name}: expected a finite time, got {state.now!r}")
        return Reading(
            float(state.now), q, float(state.gripper), bool(state.settling), tcp, command
        )

    def take(self, reading: Reading) -> None:
        """Take a state :meth:`read` checked."""
        self._now, self._q, self._gripper = reading.now, reading.q, reading.gripper
        self._settling, self._tcp, self.command = reading.settling, reading.tcp, reading.command
        self.synced = True

    # -- ArmController ------------------------------------------------------------------

    def joint_positions(self) -> FloatArray:
        """Measured joint angles (rad)."""
        return self._q.copy()

    def gripper(self) -> float:
        """Measured opening of each finger (m)."""
        return self._gripper

    def command_joints(self, q: ArrayLike, duration: float) -> None:
        """Move to ``q`` in ``duration`` s (stretched if the velocity limits need longer)."""
        target, seconds = validate_joint_command(q, duration, self.arm)
        self.command.command_joints(self._now, target, seconds, self.arm)

    def command_gripper(self, width: float) -> None:
        """Open each finger to ``width`` m (0 closes the gripper)."""
        self.command.gripper_target = validate_gripper_command(width, self.arm)

    def stop(self) -> None:
        """Hold the current position, fingers included."""
        self.command.hold(self._now, self._q, self._gripper)

    def is_commanded(self) -> bool:
        """Whether a commanded motion is under way."""
        return self.command.is_commanded(self._now)

    def is_moving(self) -> bool:
        """Whether a trajectory is playing or the arm has not yet settled."""
        return self.is_commanded() or self._settling

    def end_effector_position(self) -> FloatArray:
        """The tool centre point in the world (m)."""
        return self._tcp.copy()
