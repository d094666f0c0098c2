"""A youBot arm of the simulated workbench behind the ``ArmController`` interface.

Commands are validated exactly as on the real arm (``cobench.robot.controller``) and played as
a joint-space trajectory: a straight line in joint space from where the arm is commanded to be
to the target (the paper's linear interpolation between keyframes), timed by a minimum-jerk
profile so it starts and stops without a jolt, over the commanded duration, stretched so that
no joint's peak speed exceeds ``SPEED_MARGIN`` of its limit. The model's position actuators
track it at every physics step, with velocity feed-forward.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from cobench.robot.command_state import CommandState
from cobench.robot.controller import validate_gripper_command, validate_joint_command
from cobench.robot.youbot import YOUBOT_ARM, ArmSpec
from cobench.scene import layout


class Physics(Protocol):
    """What an arm needs of the simulation it lives in (a ``Workbench`` is one): the MuJoCo
    module, model and data, and the simulated time."""

    mujoco: Any
    model: Any
    data: Any

    @property
    def time(self) -> float: ...


FloatArray = NDArray[np.float64]

FINGER_SETTLED_SPEED = 0.002
"""m/s: below this the fingers count as still (a closed grip on a block stops them)."""

SETTLED_SPEED = 0.02
"""rad/s: below this on every joint, after its trajectory ended, the arm counts as still."""

PLANNED_STEPS = 100
"""Physics steps (0.2 s at 2 ms) of a playing trajectory whose actuator values are computed
together: numpy takes not much longer for a hundred rows than for one, and a trajectory is
seldom cut short by a new command before they are used."""


def _span(indices: NDArray[np.int_]) -> slice | NDArray[np.int_]:
    """``indices`` as a slice if they are consecutive (a slice reads faster), else as they are."""
    first = int(indices[0])
    if np.array_equal(indices, np.arange(first, first + len(indices))):
        return slice(first, first + len(indices))
    return indices


@dataclass(frozen=True, slots=True)
class _Plan:
    """The joint actuators' values at the coming physics steps of one trajectory.

    They are a function of the time and of the trajectory alone (the actuators' lead and
    range are fixed), so they hold for any command with the same ``key`` (``_key``): the
    start time, duration, start and target they were computed from, and how those were
    stored.
    """

    key: tuple[Any, ...]
    rows: dict[float, FloatArray]
    """Time (s) of each planned step → the joint actuators' values then."""


class SimArmController:
    """``ArmController`` of one simulated arm. Created by ``Workbench.arm(name)``."""

    def __init__(self, bench: Physics, name: str, arm: ArmSpec = YOUBOT_ARM) -> None:
        mujoco = bench.mujoco
        self.bench = bench
        self.name = name
        self.arm = arm
        model = bench.model

        def joint_address(joint: str) -> tuple[int, int]:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
            if jid < 0:
                raise KeyError(f"the model has no joint {joint!r}")
            return int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])

        def actuator(name: str) -> int:
            aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            if aid < 0:
                raise KeyError(f"the model has no actuator {name!r}")
            return int(aid)

        joints = [f"{name}_joint_{k}" for k in range(1, 6)]
        addresses = [joint_address(j) for j in joints]
        self._qpos = np.array([a for a, _ in addresses])
        self._qvel = np.array([d for _, d in addresses])
        self._ctrl = np.array([actuator(j) for j in joints])
        # Velocity feed-forward (cobench.sim.mjcf.tracking_ctrl): a position actuator pushes
        # kp (ctrl - q) - kv qdot, so ctrl = q_ref + (kv / kp) qdot_ref cancels the lag.
        self._lead = -model.actuator_biasprm[self._ctrl, 2] / model.actuator_gainprm[self._ctrl, 0]
        self._ctrl_low, self._ctrl_high = model.actuator_ctrlrange[self._ctrl].T.copy()
        fingers = [f"{name}_finger_l", f"{name}_finger_r"]
        self._finger_qpos = np.array([joint_address(f)[0] for f in fingers])
        self._finger_ctrl = np.array([actuator(f) for f in fingers])
        self._finger_qvel = np.array([joint_address(f)[1] for f in fingers])
        self._tcp_site = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{name}_tcp"))
        self._ctrl_span = _span(np.concatenate([self._ctrl, self._finger_ctrl]))
        """The arm's actuators, joints and fingers (a slice when they are consecutive)."""
        self._holding: CommandState | None = None
        """The command whose still setpoints ``apply_control`` last wrote (``None``: it must
        write): its target and gripper target then, and the actuators' values it left."""
        self._held_at: tuple[bytes, float] = (b"", 0.0)
        self._held_ctrl = b""
        self._options = model.opt
        """The model's physics options, a live view (``model.opt`` makes a new view each
        time): the timestep is read from it at every step, as the arm's other addresses and
        gains are taken from this model once."""
        self._plan: _Plan | None = None
        """The actuator values of the trajectory playing, for its next physics steps."""
        self.reset(np.asarray(layout.REST_POSE, dtype=np.float64))

    # -- ArmController ------------------------------------------------------------------

    def joint_positions(self) -> FloatArray:
        """Measured joint angles (rad), zero at the mechanical stops."""
        return np.array(self.bench.data.qpos[self._qpos])

    def gripper(self) -> float:
        """Measured opening of each finger (m), the mean of the two."""
        left, right = self.bench.data.qpos[self._finger_qpos].tolist()
        return float(left + right) / 2

    def command_joints(self, q: Any, duration: float) -> None:
        """Move to ``q`` in ``duration`` s (stretched if the velocity limits need longer)."""
        target, duration = validate_joint_command(q, duration, self.arm)
        self.command.command_joints(self.bench.time, target, duration, self.arm)

    def command_gripper(self, width: float) -> None:
        """Open each finger to ``width`` m (0 closes the gripper)."""
        self.command.gripper_target = validate_gripper_command(width, self.arm)

    def stop(self) -> None:
        """Hold the current position, fingers included."""
        self.command.hold(self.bench.time, self.joint_positions(), self.gripper())

    def is_commanded(self) -> bool:
        """Whether a commanded motion is under way: a trajectory playing or the fingers
        travelling (an arm pushed by something else is moving, not commanded)."""
        return self.command.is_commanded(self.bench.time)

    def is_moving(self) -> bool:
        """Whether a trajectory is playing or the arm has not yet settled."""
        return self.is_commanded() or self.settling()

    def settling(self) -> bool:
        """Whether the joints or fingers still move faster than their settled speeds."""
        if np.any(np.abs(self.bench.data.qvel[self._finger_qvel]) > FINGER_SETTLED_SPEED):
            return True
        return bool(np.any(np.abs(self.bench.data.qvel[self._qvel]) > SETTLED_SPEED))

    def joint_velocities(self) -> FloatArray:
        """Measured joint speeds (rad/s)."""
        return np.array(self.bench.data.qvel[self._qvel])

    def fingers(self) -> tuple[FloatArray, FloatArray]:
        """Each finger's opening (m) and speed (m/s), left then right (a driver's joint
        states report them one by one)."""
        data = self.bench.data
        return np.array(data.qpos[self._finger_qpos]), np.array(data.qvel[self._finger_qvel])

    def end_effector_position(self) -> FloatArray:
        """World position of the tool centre point between the fingers (m)."""
        return np.array(self.bench.data.site_xpos[self._tcp_site])

    # -- simulation ---------------------------------------------------------------------

    @property
    def trajectory_duration(self) -> float:
        """Seconds the current trajectory takes (after stretching to the speed limits)."""
        return self.command.duration

    @property
    def target(self) -> FloatArray:
        """The end of the current trajectory."""
        return np.array(self.command.target)

    @property
    def gripper_target(self) -> float:
        """The commanded finger opening."""
        return self.command.gripper_target

    def reset(self, q: FloatArray, gripper: float | None = None) -> None:
        """Put the arm at ``q`` at rest (used by ``Workbench.reset``)."""
        data = self.bench.data
        data.qpos[self._qpos] = q
        data.qvel[self._qvel] = 0.0
        data.ctrl[self._ctrl] = q
        width = self.arm.finger_max if gripper is None else gripper
        data.qpos[self._finger_qpos] = width
        data.qvel[self._finger_qvel] = 0.0
        data.ctrl[self._finger_ctrl] = width
        self.command = CommandState.holding(self.bench.time, q, width)
        """What the arm has been commanded (trajectory and gripper)."""

    def setpoint(self, t: float) -> FloatArray:
        """Where the trajectory wants the joints at time ``t`` (what the arm tracks)."""
        return self.command.setpoint(t)

    def apply_control(self, t: float) -> None:
        """Write the trajectory's setpoint at time ``t`` to the actuators (every step; an arm
        holding still whose actuators already have its setpoints is left as it is)."""
        command = self.command
        ctrl = self.bench.data.ctrl
        if self._holding is command and not command.is_commanded(t):
            # Holding still as at the last write, whose values the actuators still have:
            # writing again would write the very same numbers.
            held = (command.target.tobytes(), command.gripper_target)
            if held == self._held_at and ctrl[self._ctrl_span].tobytes() == self._held_ctrl:
                return
        timestep = float(self._options.timestep)
        ctrl[self._ctrl] = self._joint_values(command, t, timestep)
        # Fingers travel at the gripper's real speed, like the youBot's driver moves them.
        command.advance_fingers(self.arm.finger_velocity * timestep)
        ctrl[self._finger_ctrl] = command.finger_setpoint
        if command.is_commanded(t):
            self._holding = None
        else:  # the trajectory's end and the fingers' target: the same at every later step
            self._holding = command
            self._held_at = (command.target.tobytes(), command.gripper_target)
            self._held_ctrl = ctrl[self._ctrl_span].tobytes()

    def _joint_values(self, command: CommandState, t: float, timestep: float) -> FloatArray:
        """The joint actuators' values at time ``t``: the trajectory's setpoint with velocity
        feed-forward, within the actuators' range. While a trajectory plays they come from
        the plan, made here for this step and the next ``PLANNED_STEPS - 1`` (at ``t`` plus
        whole steps: where the next calls will be) when it has no row for ``t``."""
        key = _key(command)
        plan = self._plan
        if plan is not None and plan.key == key:
            row = plan.rows.get(t)
            if row is not None:
                return row
        end = command.t0 + command.duration
        if command.duration <= 0 or t >= end or not _plannable(key):
            position, velocity = command.reference(t)
            values: FloatArray = (position + self._lead * velocity).clip(
                self._ctrl_low, self._ctrl_high
            )
            return values
        times = [t]
        for _ in range(PLANNED_STEPS - 1):
            later = times[-1] + timestep
            if not later < end:
                break
            times.append(later)
        # The very operations of CommandState.reference, one row per time: each element
        # takes the same IEEE steps, so each row is bit for bit what reference(t) gives.
        s, ds = command.profile(np.array(times)[:, np.newaxis])
        delta = command.target - command.start
        position, velocity = command.start + s * delta, ds * delta
        values = (position + self._lead * velocity).clip(self._ctrl_low, self._ctrl_high)
        rows = dict(zip(times, values, strict=True))
        # A time of 0.0 equals -0.0 (and so does a start time in the key), yet each may give
        # a zero of its own sign at that instant: no row for it.
        rows.pop(0.0, None)
        self._plan = _Plan(key, rows)
        first: FloatArray = values[0]
        return first


def _key(command: CommandState) -> tuple[Any, ...]:
    """What a trajectory's actuator values depend on besides the time: its start time,
    duration, start and target, and how they are stored."""
    start, target = command.start, command.target
    return (
        command.t0,
        command.duration,
        start.tobytes(),
        target.tobytes(),
        type(command.t0),
        type(command.duration),
        start.dtype,
        target.dtype,
        start.ndim,
        target.ndim,
    )


_FLOAT64 = np.dtype(np.float64)


def _plannable(key: tuple[Any, ...]) -> bool:
    """Whether a plan computes what ``CommandState.reference`` would: for a trajectory of
    floats and joint vectors of float64 (a float32 target, say, computes in float32)."""
    return key[4:] == (float, float, _FLOAT64, _FLOAT64, 1, 1)
