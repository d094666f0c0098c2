"""Skill execution (paper §III-C, docs/design.md §4): play keyframes on an arm, one control tick
at a time, with linear interpolation in joint space between them.

``SkillExecutor`` is non-blocking and has no clock: ``start(skill, now)`` commands the first
keyframe and every ``update(now)`` (each control tick) checks whether the arm has arrived
(``controller.is_moving()`` is false and the fingers have had time to get there) and, if so,
commands the next. Each joint motion is a straight line in joint space over the shortest
duration the joint velocity limits allow (``max_joint_speed_duration``, divided by ``speed``);
the fingers move at the same time. Progress is reported as ``events``.

A keyframe recorded relative to an object (``tcp_from_{object}_*``, see
``cobench.skills.features``) is turned into joint angles when the arm sets off for it: the
object's current position (from the ``World``) plus the recorded offset is the TCP target,
solved by the injected ``solve(world_point, q_seed)``, seeded with the keyframe's recorded joint
values. So a skill follows an object that moved since training. If ``solve`` finds nothing,
the execution fails with the reason.

``staged_demonstration`` gives the instructor's staged keyframe sequence (paper §IV-3), which
the same executor plays.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from cobench.robot.controller import ArmController, max_joint_speed_duration
from cobench.robot.kinematics import FloatArray
from cobench.robot.youbot import YOUBOT_ARM, ArmSpec
from cobench.skills.features import (
    FeatureKind,
    World,
    feature_arm,
    gripper_target,
    joint_target,
    parse_feature,
    relative_offset,
    state_reference,
)
from cobench.skills.model import Skill, SkillError, SkillState, staged_keyframes

__all__ = [
    "ExecutionEvent",
    "ExecutionState",
    "ExecutorError",
    "SkillExecutor",
    "Solver",
    "check_playable",
    "staged_demonstration",
]

Solver = Callable[[FloatArray, FloatArray], npt.ArrayLike | None]
"""``solve(world_point, q_seed) -> q | None``: joint angles putting the TCP at a world point."""


class ExecutorError(RuntimeError):
    """An executor call out of order (``pause`` when not running, ``start`` while running)."""


class ExecutionState(enum.Enum):
    """Where an execution is."""

    IDLE = "idle"
    """Nothing started yet."""
    RUNNING = "running"
    """Moving to a keyframe."""
    PAUSED = "paused"
    """Stopped mid-way; ``resume`` sets off again for the keyframe it was heading to."""
    DONE = "done"
    """Every keyframe reached."""
    ABORTED = "aborted"
    """Stopped for good by ``abort``."""
    FAILED = "failed"
    """Could not go on (``reason`` says why): no IK solution, a refused command, a blocked arm."""


@dataclass(frozen=True, slots=True)
class ExecutionEvent:
    """Progress of an execution.

    ``kind`` is ``keyframe`` (keyframe ``keyframe`` of the played sequence reached), ``done``,
    ``paused``, ``resumed``, ``aborted`` or ``failed`` (with ``reason``); ``keyframe`` and
    ``state_id`` name the keyframe reached or being headed for (``None`` when there is none).
    """

    t: float
    kind: str
    keyframe: int | None
    state_id: str | None
    reason: str = ""


def staged_demonstration(skill: Skill, repetitions: int) -> tuple[str, ...]:
    """The instructor's staged demonstration after ``repetitions`` rounds (paper §IV-3).

    With ``K = staged_keyframes(skill, repetitions) = (k_1, ..., k_m)`` (the first
    ``repetitions`` non-goal states of the skill's path), the sequence is ``K`` forward, then in
    reverse back to the first state: ``(k_1, ..., k_m, k_{m-1}, ..., k_1)``. So 0 repetitions
    give ``()``, 1 gives ``(k_1,)``, 2 give ``(k_1, k_2, k_1)``, 3 give
    ``(k_1, k_2, k_3, k_2, k_1)``; past the number of non-goal states it stops growing.
    """
    forward = staged_keyframes(skill, repetitions)
    return forward + tuple(reversed(forward[:-1]))


def check_playable(
    skill: Skill,
    keyframes: Sequence[str] | None = None,
    *,
    arm: ArmSpec = YOUBOT_ARM,
    relative: bool = True,
) -> list[str]:
    """Why the keyframes (``skill.path()`` by default) cannot be played on ``arm``: joint
    values outside the joint limits, finger openings outside ``[0, finger_max]``, and, unless
    ``relative`` (an executor with a world and a solver), object-relative keyframes. Empty if
    they can."""
    problems: list[str] = []
    sequence = skill.path() if keyframes is None else tuple(keyframes)
    seen: set[str] = set()
    for sid in sequence:
        if sid in seen:
            continue
        seen.add(sid)
        state = skill.state(sid)
        for name, value in state.values.items():
            feature = parse_feature(name, arm)
            if feature.kind is FeatureKind.JOINT:
                assert feature.joint is not None
                joint = arm.joints[feature.joint]
                if not joint.contains(value):
                    problems.append(
                        f"state {sid}: {name} = {value:.6g} rad is outside the joint limits "
                        f"[{joint.lower:g}, {joint.upper:g}]"
                    )
            elif feature.kind is FeatureKind.FINGER and not 0.0 <= value <= arm.finger_max:
                problems.append(
                    f"state {sid}: {name} = {value:.6g} m is outside [0, {arm.finger_max:g}] m"
                )
        reference = state_reference(skill, state)
        if reference is not None and not relative:
            problems.append(
                f"state {sid} is relative to {reference!r}: the executor needs a world and a solver"
            )
    return problems


class SkillExecutor:
    """Plays skills on ``controller``.

    Args:
        controller: the arm.
        arm: the arm's name in feature names (``left_arm``); by default the one the skill's
            joint and finger features name.
        world: where objects are (needed for object-relative keyframes).
        solve: ``solve(world_point, q_seed) -> q | None`` (needed for object-relative
            keyframes); in simulation ``cobench.sim.skill_world.world_solver``.
        spec: the arm's description (limits, finger speed).
        speed: fraction of the joint velocity limits to move at, in ``(0, 1]``.
        gripper_settle: extra time (s) given to the fingers after their stroke time
            (``|Δ opening| / finger_velocity``), since ``is_moving`` may not cover them and a
            finger closing on a block stops short of its target.
        reach_tolerance: largest joint error (rad) at which an arm that stopped counts as
            having reached its keyframe; farther, the execution fails (blocked). ``None``
            accepts wherever it stops.
        patience: a keyframe fails if not reached within ``patience`` times its commanded
            duration plus 2 s.
    """

    def __init__(
        self,
        controller: ArmController,
        *,
        arm: str | None = None,
        world: World | None = None,
        solve: Solver | None = None,
        spec: ArmSpec = YOUBOT_ARM,
        speed: float = 1.0,
        gripper_settle: float = 0.1,
        reach_tolerance: float | None = 0.05,
        patience: float = 3.0,
    ) -> None:
        if not (isinstance(speed, int | float) and 0.0 < speed <= 1.0):
            raise ValueError(f"speed must be a fraction of the speed limits in (0, 1], {speed!r}")
        for what, value in (("gripper_settle", gripper_settle), ("patience", patience)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{what} must be finite and >= 0, got {value!r}")
        if reach_tolerance is not None and not reach_tolerance > 0.0:
            raise ValueError(f"reach_tolerance must be > 0 rad or None, got {reach_tolerance!r}")
        self.controller = controller
        self.arm = arm
        self.world = world
        self.solve = solve
        self.spec = spec
        self.speed = float(speed)
        self.gripper_settle = float(gripper_settle)
        self.reach_tolerance = reach_tolerance
        self.patience = float(patience)
        self._state = ExecutionState.IDLE
        self._events: list[ExecutionEvent] = []
        self._skill: Skill | None = None
        self._sequence: tuple[str, ...] = ()
        self._index = 0
        self._visited: list[str] = []
        self._arm_name = ""
        self._now = 0.0
        self._target: FloatArray | None = None
        self._settle_until = 0.0
        self._deadline = math.inf
        self.reason = ""
        """Why the execution failed (empty otherwise)."""

    # -- what is happening -----------------------------------------------------------------

    @property
    def state(self) -> ExecutionState:
        """Where the execution is."""
        return self._state

    @property
    def events(self) -> tuple[ExecutionEvent, ...]:
        """Every event since the executor was made, oldest first."""
        return tuple(self._events)

    @property
    def skill(self) -> Skill | None:
        """The skill being (or last) played."""
        return self._skill

    @property
    def sequence(self) -> tuple[str, ...]:
        """The state ids being (or last) played, in order."""
        return self._sequence

    @property
    def index(self) -> int:
        """Index in ``sequence`` of the keyframe being headed for (its length once done)."""
        return self._index

    @property
    def visited(self) -> tuple[str, ...]:
        """The state ids reached so far in this execution (for ``record_execution``)."""
        return tuple(self._visited)

    @property
    def active(self) -> bool:
        """Whether an execution is running or paused."""
        return self._state in (ExecutionState.RUNNING, ExecutionState.PAUSED)

    # -- control -------------------------------------------------------------------------

    def start(self, skill: Skill, now: float, keyframes: Sequence[str] | None = None) -> None:
        """Begin playing ``keyframes`` of ``skill`` (its ``path()`` by default; e.g. a
        ``staged_demonstration``) at time ``now``; commands the first keyframe.

        ``SkillError`` (and nothing moves) if the skill cannot be played: no path, values
        outside the limits, object-relative keyframes without a world and a
        solver, features of another arm; ``KeyError`` for keyframes the skill does not have.
        An empty ``keyframes`` is done at once.
        """
        if self.active:
            raise ExecutorError(
                f"already playing {self._skill.name if self._skill else '?'!r}; abort() first"
            )
        t = self._check_time(now, allow_earlier=True)
        if keyframes is None:
            sequence = skill.path()
            if not sequence:
                raise SkillError(f"skill {skill.name!r} has no initiate state: nothing to play")
        else:
            sequence = tuple(keyframes)
            for sid in sequence:
                skill.state(sid)
        arm = self._arm_of(skill)
        relative = self.world is not None and self.solve is not None
        problems = check_playable(skill, sequence, arm=self.spec, relative=relative)
        if problems:
            raise SkillError(f"skill {skill.name!r} cannot be played: " + "; ".join(problems))
        self._now = t
        self._skill, self._sequence, self._arm_name = skill, sequence, arm
        self._index, self._visited, self.reason = 0, [], ""
        self._state = ExecutionState.RUNNING
        if not sequence:
            self._finish(ExecutionState.DONE, "done")
            return
        self._command(t)

    def _arm_of(self, skill: Skill) -> str:
        named = feature_arm(skill.features, self.spec)
        if self.arm is not None and named is not None and named != self.arm:
            raise SkillError(
                f"skill {skill.name!r} drives {named!r}, but this executor drives {self.arm!r} "
                "(see cobench.skills.features.retarget)"
            )
        arm = self.arm or named
        if arm is None:
            raise SkillError(
                f"skill {skill.name!r} names no arm in its features; give the executor arm="
            )
        return arm

    def update(self, now: float) -> ExecutionState:
        """One control tick at time ``now``: if the arm has reached the keyframe it was heading
        for, report it and command the next. Returns the state."""
        t = self._check_time(now)
        self._now = t
        if self._state is not ExecutionState.RUNNING:
            return self._state
        if self.controller.is_moving() or t < self._settle_until:
            if t > self._deadline:
                self._fail(f"keyframe {self._index} ({self._current_id()}) not reached in time")
            return self._state
        if self._target is not None and self.reach_tolerance is not None:
            error = float(np.max(np.abs(self.controller.joint_positions() - self._target)))
            if error > self.reach_tolerance:
                self._fail(
                    f"the arm stopped {error:.3f} rad from keyframe {self._index} "
                    f"({self._current_id()}), beyond {self.reach_tolerance:g} rad: blocked?"
                )
                return self._state
        self._event("keyframe")
        self._visited.append(self._current_id())
        self._index += 1
        if self._index == len(self._sequence):
            self._finish(ExecutionState.DONE, "done")
        else:
            self._command(t)
        return self._state

    def pause(self, now: float | None = None) -> None:
        """Stop the arm where it is; ``resume`` continues to the same keyframe."""
        self._require(ExecutionState.RUNNING, "pause")
        self._now = self._check_time(self._now if now is None else now)
        self.controller.stop()
        self._state = ExecutionState.PAUSED
        self._event("paused")

    def resume(self, now: float | None = None) -> None:
        """Set off again for the keyframe the pause interrupted."""
        self._require(ExecutionState.PAUSED, "resume")
        self._now = self._check_time(self._now if now is None else now)
        self._state = ExecutionState.RUNNING
        self._event("resumed")
        self._command(self._now)

    def abort(self, now: float | None = None) -> None:
        """Stop the arm and end the execution."""
        if not self.active:
            raise ExecutorError(f"cannot abort: the executor is {self._state.value}, not playing")
        self._now = self._check_time(self._now if now is None else now)
        self.controller.stop()
        self._finish(ExecutionState.ABORTED, "aborted")

    # -- internals -----------------------------------------------------------------------

    def _require(self, state: ExecutionState, action: str) -> None:
        if self._state is not state:
            raise ExecutorError(
                f"cannot {action}: the executor is {self._state.value}, not {state.value}"
            )

    def _check_time(self, now: float, allow_earlier: bool = False) -> float:
        t = float(now)
        if not math.isfinite(t):
            raise ValueError(f"now must be a finite time in seconds, got {now!r}")
        if not allow_earlier and t < self._now:
            raise ValueError(f"time went backwards: now = {t!r} s after {self._now!r} s")
        return t

    def _current_id(self) -> str:
        return self._sequence[self._index]

    def _event(self, kind: str, reason: str = "") -> None:
        inside = self._index < len(self._sequence)
        self._events.append(
            ExecutionEvent(
                self._now,
                kind,
                self._index if inside else None,
                self._current_id() if inside else None,
                reason,
            )
        )

    def _finish(self, state: ExecutionState, kind: str, reason: str = "") -> None:
        self._state = state
        self._target = None
        self._event(kind, reason)

    def _fail(self, reason: str) -> None:
        self.controller.stop()
        self.reason = reason
        self._finish(ExecutionState.FAILED, "failed", reason)

    def _command(self, now: float) -> None:
        assert self._skill is not None
        state = self._skill.state(self._current_id())
        current = self.controller.joint_positions()
        q = self._joint_goal(state, current)
        if q is None:
            return
        duration = max_joint_speed_duration(current, q, self.spec) / self.speed
        try:
            self.controller.command_joints(q, duration)
            width = gripper_target(state.values, self._arm_name)
            stroke = 0.0
            if width is not None:
                stroke = abs(width - self.controller.gripper()) / self.spec.finger_velocity
                self.controller.command_gripper(width)
        except ValueError as error:
            self._fail(f"keyframe {self._index} ({state.id}): the arm refused it: {error}")
            return
        except Exception as error:  # the controller itself broke: stop, fail, tell the caller
            self._fail(f"keyframe {self._index} ({state.id}): the controller raised: {error}")
            raise
        self._target = q
        self._settle_until = now + (stroke + self.gripper_settle if stroke > 0 else 0.0)
        self._deadline = now + self.patience * max(duration, stroke) + 2.0

    def _joint_goal(self, state: SkillState, current: FloatArray) -> FloatArray | None:
        assert self._skill is not None
        seed = joint_target(state.values, self._arm_name, current, self.spec)
        reference = state_reference(self._skill, state)
        if reference is None:
            return seed
        assert self.world is not None  # start() checked both
        assert self.solve is not None
        offset = relative_offset(state.values, reference)
        assert offset is not None
        try:
            centre = np.asarray(self.world.object_position(reference), dtype=np.float64)
        except KeyError:
            self._fail(f"keyframe {self._index} ({state.id}): the world has no {reference!r}")
            return None
        point = centre + offset
        solution = self.solve(point, seed)
        if solution is None:
            self._fail(
                f"keyframe {self._index} ({state.id}): no joint angles put the TCP at "
                f"{np.round(point, 4).tolist()} ({reference} + {np.round(offset, 4).tolist()})"
            )
            return None
        q = np.asarray(solution, dtype=np.float64)
        if q.shape != (self.spec.dof,) or not np.all(np.isfinite(q)):
            self._fail(f"keyframe {self._index} ({state.id}): the solver returned {solution!r}")
            return None
        return q
