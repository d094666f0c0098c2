"""``check_controller``: the checks every ``ArmController`` (fake, simulated, real) must pass.

In the spirit of Gymnasium's ``check_env``: one function, run against any implementation,
that fails with a ``ConformanceError`` saying what was expected and what happened. It drives
the arm, so on hardware run it with a clear workspace: it moves to ``home`` (the candle by
default), then by ``offset`` from there, and opens and closes the gripper.

Time passes only through the ``advance(dt)`` callable the caller provides (a fake's
``advance``, a simulation's step function, or ``time.sleep`` on hardware).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from cobench.robot.controller import ArmController, max_joint_speed_duration
from cobench.robot.kinematics import FloatArray, tcp_position
from cobench.robot.youbot import YOUBOT_ARM, ArmSpec

__all__ = ["ConformanceError", "ConformanceLimits", "check_controller"]


class ConformanceError(AssertionError):
    """A controller broke the ``ArmController`` contract."""


@dataclass(frozen=True)
class ConformanceLimits:
    """Tolerances of ``check_controller``; loosen them for arms with real dynamics."""

    dt: float = 0.02
    """Time step between observations (s)."""
    joint_tolerance: float = 0.01
    """Largest joint error once a motion has settled (rad)."""
    position_tolerance: float = 0.005
    """Largest TCP error against forward kinematics (m)."""
    gripper_tolerance: float = 0.001
    """Largest finger error once the gripper has settled (m)."""
    speed_factor: float = 1.2
    """Observed joint speed may exceed the limit by this factor (tracking overshoot)."""
    settle_time: float = 3.0
    """Time allowed after a motion's duration for it to come to rest (s)."""
    stop_drift: float = 0.05
    """How far a joint may travel after ``stop()`` (rad)."""


_DEFAULT_OFFSET = (0.4, -0.3, 0.3, -0.3, 0.5)


def _fail(check: str, message: str) -> ConformanceError:
    return ConformanceError(f"{check}: {message}")


class _Run:
    """State of one ``check_controller`` run: the controller, time and what was observed."""

    def __init__(
        self,
        controller: ArmController,
        advance: Callable[[float], None],
        arm: ArmSpec,
        limits: ConformanceLimits,
    ) -> None:
        self.c, self.advance, self.arm, self.lim = controller, advance, arm, limits
        self.samples: list[tuple[FloatArray, FloatArray]] = []
        """Settled (joint angles, TCP) pairs, for the frame-free FK check."""

    def state(self, check: str) -> FloatArray:
        q = np.asarray(self.c.joint_positions(), dtype=float)
        if q.shape != (self.arm.dof,) or not np.all(np.isfinite(q)):
            raise _fail(check, f"joint_positions() must be {self.arm.dof} finite angles, got {q!r}")
        tol = self.lim.joint_tolerance
        for joint, value in zip(self.arm.joints, q, strict=True):
            if not joint.contains(float(value), tol):
                raise _fail(
                    check,
                    f"{joint.name} = {value:.4f} rad is outside [{joint.lower}, {joint.upper}]",
                )
        width = self.c.gripper()
        if not (
            isinstance(width, float | np.floating)
            and np.isfinite(width)
            and -self.lim.gripper_tolerance
            <= width
            <= self.arm.finger_max + self.lim.gripper_tolerance
        ):
            raise _fail(
                check, f"gripper() must be a float in [0, {self.arm.finger_max}], got {width!r}"
            )
        ee = np.asarray(self.c.end_effector_position(), dtype=float)
        if ee.shape != (3,) or not np.all(np.isfinite(ee)):
            raise _fail(check, f"end_effector_position() must be 3 finite numbers, got {ee!r}")
        return q

    def settle(self, check: str) -> FloatArray:
        """Advance until the controller reports rest; fail after ``settle_time``."""
        waited = 0.0
        while self.c.is_moving():
            if waited >= self.lim.settle_time:
                raise _fail(check, f"still is_moving() {waited:.2f} s after the motion should end")
            self.advance(self.lim.dt)
            waited += self.lim.dt
            self.state(check)
        q = self.state(check)
        self.samples.append((q, np.asarray(self.c.end_effector_position(), dtype=float)))
        return q

    def move(self, check: str, target: FloatArray, duration: float) -> FloatArray:
        """Command a motion, watch it, let it settle and check that it arrived."""
        q = self.state(check)
        least = max(duration, max_joint_speed_duration(q, target, self.arm))
        self.c.command_joints(target, duration)
        elapsed, previous = 0.0, q
        velocity = np.asarray(self.arm.velocity)
        trivial = np.max(np.abs(target - q)) < 10 * self.lim.joint_tolerance
        while elapsed < least:
            self.advance(self.lim.dt)
            elapsed += self.lim.dt
            moving = self.c.is_moving()
            now = self.state(check)
            speed = np.abs(now - previous) / self.lim.dt
            fast = speed > velocity * self.lim.speed_factor
            if np.any(fast):
                k = int(np.argmax(fast))
                raise _fail(
                    check,
                    f"{self.arm.joints[k].name} moved at {speed[k]:.3f} rad/s, above its limit "
                    f"{velocity[k]:.3f} rad/s",
                )
            previous = now
            if elapsed < 0.8 * least and not trivial:
                if not moving:
                    raise _fail(
                        check,
                        f"is_moving() was False {elapsed:.2f} s into a {least:.2f} s motion",
                    )
                # Half-way through, any sensible time profile (linear, trapezoidal, minimum
                # jerk) is still about half-way along the path.
                early = elapsed < 0.5 * least
                if (
                    early
                    and np.max(np.abs(now - target)) <= self.lim.joint_tolerance
                    and least > 0.5
                ):
                    raise _fail(
                        check,
                        f"arrived after {elapsed:.2f} s, before the {least:.2f} s the speed "
                        "limits and duration allow",
                    )
        final = self.settle(check)
        self.expect_at(check, final, target)
        return final

    def expect_at(self, check: str, q: FloatArray, target: FloatArray) -> None:
        error = np.abs(q - target)
        if np.max(error) > self.lim.joint_tolerance:
            k = int(np.argmax(error))
            raise _fail(
                check,
                f"{self.arm.joints[k].name} settled at {q[k]:.4f} rad, commanded {target[k]:.4f} "
                f"(tolerance {self.lim.joint_tolerance} rad)",
            )

    def gripper_to(self, check: str, width: float) -> None:
        self.c.command_gripper(width)
        self.advance(self.lim.dt)
        self.settle(check)
        waited = 0.0
        while abs(self.c.gripper() - width) > self.lim.gripper_tolerance:
            if waited >= self.lim.settle_time:
                raise _fail(
                    check,
                    f"gripper() = {self.c.gripper():.4f} m, commanded {width:.4f} m "
                    f"(tolerance {self.lim.gripper_tolerance} m)",
                )
            self.advance(self.lim.dt)
            waited += self.lim.dt
            self.state(check)


def _check_gripper_motion(run: _Run, arm: ArmSpec) -> None:
    """While the fingers travel ``is_moving()`` is True; ``stop()`` leaves them where they are."""
    check = "gripper motion"
    controller, limits = run.c, run.lim
    controller.command_gripper(arm.finger_max)
    run.gripper_to(check, arm.finger_max)
    controller.command_gripper(0.0)
    run.advance(limits.dt)
    if abs(controller.gripper()) > limits.gripper_tolerance and not controller.is_moving():
        raise _fail(
            check,
            f"is_moving() is False while the fingers travel (at {controller.gripper():.4f} m, "
            "commanded 0 m)",
        )
    stroke = arm.finger_max / arm.finger_velocity
    for _ in range(max(0, round(stroke / 3 / limits.dt) - 1)):
        run.advance(limits.dt)
    controller.stop()
    halted = controller.gripper()
    if halted <= limits.gripper_tolerance:
        return  # the fingers closed faster than the spec's speed: nothing left to stop
    run.settle(check)
    if abs(controller.gripper() - halted) > limits.gripper_tolerance:
        raise _fail(
            check,
            f"the fingers moved from {halted:.4f} m to {controller.gripper():.4f} m after stop()",
        )


def _bad_joint_commands(arm: ArmSpec, home: FloatArray) -> list[tuple[str, npt.ArrayLike, float]]:
    bad: list[tuple[str, npt.ArrayLike, float]] = [
        ("too few joints", home[:-1], 1.0),
        ("too many joints", np.append(home, 0.0), 1.0),
        ("a 2-D array", home[None, :], 1.0),
        ("a string", "home", 1.0),
        ("negative duration", home, -1.0),
        ("NaN duration", home, float("nan")),
        ("infinite duration", home, float("inf")),
    ]
    for k, joint in enumerate(arm.joints):
        for label, value in (
            ("below", joint.lower - 0.05),
            ("above", joint.upper + 0.05),
            ("NaN", float("nan")),
            ("infinite", float("inf")),
        ):
            q = home.copy()
            q[k] = value
            bad.append((f"{joint.name} {label} its limits", q, 1.0))
    return bad


def _expect_rejected(run: _Run, check: str, send: Callable[[], None], rest: FloatArray) -> None:
    width = run.c.gripper()
    try:
        send()
    except ValueError:
        pass
    except Exception as exc:  # a wrong exception type is itself a failure
        raise _fail(check, f"raised {type(exc).__name__} ({exc}), expected ValueError") from exc
    else:
        raise _fail(check, "was accepted; expected ValueError")
    for _ in range(5):
        run.advance(run.lim.dt)
    if run.c.is_moving():
        raise _fail(check, "was rejected but the controller is_moving()")
    run.expect_at(check + " (nothing may move)", run.state(check), rest)
    if abs(run.c.gripper() - width) > run.lim.gripper_tolerance:
        raise _fail(check, "was rejected but the gripper moved")


def _check_fk(run: _Run, base: npt.ArrayLike | None) -> None:
    check = "end_effector_position matches forward kinematics"
    tol = run.lim.position_tolerance
    fk = [tcp_position(q, run.arm, np.eye(4) if base is None else base) for q, _ in run.samples]
    ee = [e for _, e in run.samples]
    if base is not None:
        for (q, e), f in zip(run.samples, fk, strict=True):
            if np.linalg.norm(e - f) > tol:
                raise _fail(check, f"at q={q.round(4).tolist()}: reported {e}, FK gives {f}")
        return
    # Base frame unknown: distances between TCPs are the same in every frame.
    for i in range(len(ee)):
        for j in range(i + 1, len(ee)):
            reported = np.linalg.norm(ee[i] - ee[j])
            expected = np.linalg.norm(fk[i] - fk[j])
            if abs(reported - expected) > 2 * tol:
                raise _fail(
                    check,
                    f"TCPs {reported:.4f} m apart, FK of their joint angles says {expected:.4f} m",
                )


def check_controller(
    controller: ArmController,
    advance: Callable[[float], None],
    *,
    arm: ArmSpec = YOUBOT_ARM,
    base: npt.ArrayLike | None = None,
    home: npt.ArrayLike | None = None,
    offset: npt.ArrayLike = _DEFAULT_OFFSET,
    limits: ConformanceLimits = ConformanceLimits(),
) -> list[str]:
    """Run every check on ``controller``; returns the names of the checks passed.

    ``base`` (4x4, arm base in world) enables an absolute check of ``end_effector_position``;
    without it the check compares distances between poses, which needs no frame. Raises
    ``ConformanceError`` on the first failure.
    """
    run = _Run(controller, advance, arm, limits)
    passed: list[str] = []
    home_q = np.array(arm.candle if home is None else home, dtype=float)
    target = np.clip(
        home_q + np.asarray(offset, dtype=float),
        np.asarray(arm.lower) + 0.05,
        np.asarray(arm.upper) - 0.05,
    )

    run.state("initial state")
    run.settle("initial state")
    passed.append("state is well formed")

    run.move("move to home", home_q, 1.0)
    passed.append("reaches a commanded pose")

    for label, q, duration in _bad_joint_commands(arm, home_q):
        _expect_rejected(
            run,
            f"command_joints with {label}",
            functools.partial(controller.command_joints, q, duration),
            home_q,
        )
    for label, width in (
        ("negative width", -0.001),
        ("width above finger_max", arm.finger_max + 0.001),
        ("NaN width", float("nan")),
        ("infinite width", float("inf")),
    ):
        _expect_rejected(
            run,
            f"command_gripper with {label}",
            functools.partial(controller.command_gripper, width),
            home_q,
        )
    passed.append("rejects invalid commands without moving")

    run.move("timed move", target, 1.5)
    passed.append("moves within duration and speed limits, reports is_moving")

    run.move("move with duration 0 (speed-limited)", home_q, 0.0)
    passed.append("stretches too-short durations to the speed limits")

    check = "stop"
    slow = 3.0
    controller.command_joints(target, slow)
    for _ in range(round(slow / 3 / limits.dt)):
        advance(limits.dt)
    controller.stop()
    halted = run.state(check)
    if np.max(np.abs(halted - home_q)) <= limits.joint_tolerance:
        raise _fail(check, f"the arm had not started {slow / 3:.2f} s into a {slow} s motion")
    final = run.settle(check)
    drift = np.max(np.abs(final - halted))
    if drift > limits.stop_drift:
        raise _fail(check, f"joints travelled {drift:.4f} rad after stop()")
    if np.max(np.abs(final - target)) <= limits.joint_tolerance:
        raise _fail(check, "the arm went on to the target after stop()")
    run.move("move after stop", home_q, 1.0)
    passed.append("stop() halts the arm")

    run.gripper_to("open gripper", arm.finger_max)
    run.gripper_to("close gripper", 0.0)
    run.gripper_to("half-open gripper", arm.finger_max / 2)
    passed.append("gripper reaches commanded widths")

    _check_gripper_motion(run, arm)
    passed.append("a moving gripper is_moving(), and stop() halts it")

    _check_fk(run, base)
    passed.append("end_effector_position matches forward kinematics")
    return passed
