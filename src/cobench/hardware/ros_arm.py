"""``RosArmController``: any ros2_control arm, through its rosbridge server, behind the
``ArmController`` interface the executive, the trainer and ``check_controller`` use.

It speaks only the standard interfaces a ros2_control arm has, over rosbridge v2 (with
roslibpy, the rosbridge client library: ``pip install 'cobench[ros]'``):

- ``<ns>/joint_states`` (``sensor_msgs/msg/JointState``) in: the measured joints and fingers;
- ``<ns>/arm_controller/joint_trajectory`` (``trajectory_msgs/msg/JointTrajectory``) out: a
  JointTrajectoryController's topic. A motion is one point at its (speed-limited) duration; a
  stop is an empty trajectory, on which the controller holds where the arm is;
- ``<ns>/gripper_controller/commands`` (``std_msgs/msg/Float64MultiArray``) out: a forward
  position controller, one opening per finger joint.

Names and limits come from a :class:`~cobench.hardware.profile.RosArmProfile`. Every command
is checked against the profile's limits before anything is sent (``ValueError`` naming the
joint; nothing moves). A joint state that misses a joint or is not finite is dropped and
counted. When no state has come for the profile's ``state_timeout``, the controller sends the
stop and raises :class:`ArmConnectionError` from then on; when the connection is lost, it
raises too (the arm's own driver must then stop it: the simulated one does, see
``cobench.runtime.ros_arms``).

Given an emergency stop latch (:class:`~cobench.robot.estop.EStopLatch`), the controller obeys
it itself: the moment it engages, the arm is sent the stop (from the thread that engaged it),
and while it holds every command raises :class:`ArmStoppedError` and nothing is sent.

The arm's clock is the stamps of its joint states: a motion is under way until its stamp plus
its duration, or while a joint or finger still moves faster than its settled speed.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

import numpy as np
import numpy.typing as npt

from cobench.hardware.profile import RosArmProfile, youbot_profile
from cobench.robot.controller import (
    max_joint_speed_duration,
    validate_gripper_command,
    validate_joint_command,
)
from cobench.robot.estop import EStopLatch, EStopTransition
from cobench.robot.kinematics import FloatArray, end_effector_position

__all__ = [
    "INSTALL_HINT",
    "ArmConnectionError",
    "ArmStoppedError",
    "JointStateReading",
    "RosArmController",
    "parse_joint_state",
    "rosbridge_address",
]

log = logging.getLogger(__name__)

INSTALL_HINT = "driving an arm over ROS needs roslibpy: pip install 'cobench[ros]'"

SETTLED_SPEED = 0.02
"""rad/s: below this on every joint, after its motion's duration, the arm counts as still
(the simulated arm's threshold)."""

FINGER_SETTLED_SPEED = 0.002
"""m/s: below this the fingers count as still (a grip closed on a block stops them)."""

JOINT_STATE = "sensor_msgs/msg/JointState"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"


class ArmConnectionError(RuntimeError):
    """The arm's rosbridge connection or its joint states failed: nothing more is sent."""


class ArmStoppedError(RuntimeError):
    """A command while the emergency stop holds the arm: refused, nothing sent."""


def rosbridge_address(url: str) -> tuple[str, int, bool]:
    """``(host, port, secure)`` of a rosbridge URL such as ``ws://127.0.0.1:9090``;
    ``ValueError`` saying what is expected."""
    parts = urlsplit(url)
    if parts.scheme not in ("ws", "wss") or not parts.hostname:
        raise ValueError(f"rosbridge URL must look like ws://HOST:PORT, got {url!r}")
    try:
        port = parts.port or (443 if parts.scheme == "wss" else 9090)
    except ValueError:
        raise ValueError(f"rosbridge URL {url!r} has a bad port") from None
    if parts.path not in ("", "/"):
        raise ValueError(f"rosbridge URL {url!r}: the server is at the root path, not {parts.path}")
    return parts.hostname, port, parts.scheme == "wss"


@dataclass(frozen=True, slots=True)
class JointStateReading:
    """One joint state, in the profile's order: the arm's joints, then its fingers."""

    stamp: float
    q: FloatArray
    dq: FloatArray
    fingers: FloatArray
    finger_speeds: FloatArray


def _stamp(header: object) -> float:
    stamp = header.get("stamp") if isinstance(header, dict) else None
    if not isinstance(stamp, dict):
        raise ValueError("header.stamp missing")
    sec, nanosec = stamp.get("sec"), stamp.get("nanosec", stamp.get("nsec", 0))
    if not isinstance(sec, int) or not isinstance(nanosec, int):
        raise ValueError(f"header.stamp must have integer sec and nanosec, got {stamp!r}")
    return sec + nanosec / 1e9


def parse_joint_state(msg: object, profile: RosArmProfile) -> JointStateReading:
    """The profile's joints of a ``sensor_msgs/JointState`` (as rosbridge's JSON); other joints
    are ignored. ``ValueError`` naming what is missing or wrong."""
    if not isinstance(msg, dict):
        raise ValueError(f"a joint state must be a JSON object, got {type(msg).__name__}")
    names, positions = msg.get("name"), msg.get("position")
    velocities = msg.get("velocity") or []
    if not isinstance(names, list) or not isinstance(positions, list):
        raise ValueError("a joint state needs 'name' and 'position' lists")
    if len(positions) != len(names) or len(velocities) not in (0, len(names)):
        raise ValueError(
            f"a joint state has {len(names)} names, {len(positions)} positions and "
            f"{len(velocities)} velocities"
        )
    index = {name: k for k, name in enumerate(names) if isinstance(name, str)}
    wanted = (*profile.joints, *profile.fingers)
    missing = [name for name in wanted if name not in index]
    if missing:
        raise ValueError(f"the joint state has no {', '.join(missing)}")
    try:
        pos = np.array([float(positions[index[n]]) for n in wanted])
        vel = np.array([float(velocities[index[n]]) if velocities else 0.0 for n in wanted])
    except (TypeError, ValueError):
        raise ValueError("joint positions and velocities must be numbers") from None
    if not (np.isfinite(pos).all() and np.isfinite(vel).all()):
        raise ValueError("joint positions and velocities must be finite")
    dof = len(profile.joints)
    return JointStateReading(_stamp(msg.get("header")), pos[:dof], vel[:dof], pos[dof:], vel[dof:])


def _duration(seconds: float) -> dict[str, int]:
    whole = math.floor(seconds)
    return {"sec": int(whole), "nanosec": min(round((seconds - whole) * 1e9), 999_999_999)}


def trajectory_message(
    joints: tuple[str, ...], q: FloatArray | None, seconds: float
) -> dict[str, Any]:
    """A ``trajectory_msgs/JointTrajectory`` to ``q`` at ``seconds`` from now (a zero stamp:
    start at once), or with no points (``q`` None): stop and hold."""
    points = []
    if q is not None:
        points.append(
            {
                "positions": [float(v) for v in q],
                "velocities": [],
                "accelerations": [],
                "effort": [],
                "time_from_start": _duration(seconds),
            }
        )
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": list(joints),
        "points": points,
    }


def gripper_message(width: float, fingers: int) -> dict[str, Any]:
    """A ``std_msgs/Float64MultiArray`` giving each of ``fingers`` the opening ``width``."""
    return {"layout": {"dim": [], "data_offset": 0}, "data": [float(width)] * fingers}


def _roslibpy() -> Any:
    try:
        import roslibpy  # type: ignore[import-untyped]
    except ImportError:
        raise ImportError(INSTALL_HINT) from None
    return roslibpy


class RosArmController:
    """``ArmController`` of a ros2_control arm behind a rosbridge server.

    Args:
        url: the rosbridge server (``ws://HOST:PORT``).
        namespace: the arm's namespace (``/arm_1``): its topics are below it.
        profile: its joint names, limits and topics (the shipped youBot's by default).
        base: the arm base's pose in the table frame (4x4), for the TCP by forward kinematics.
        token: the server's shared secret, if it has one (sent as ``Authorization: Bearer``).
        latch: the emergency stop this arm obeys (None: none).
        clock: wall-clock seconds, for the state timeout.
    """

    def __init__(
        self,
        url: str,
        namespace: str,
        profile: RosArmProfile | None = None,
        *,
        base: npt.ArrayLike | None = None,
        token: str | None = None,
        latch: EStopLatch | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.profile = profile = youbot_profile() if profile is None else profile
        self.arm = profile.arm
        self.url, self.namespace, self.clock = url, namespace, clock
        self.base = np.eye(4) if base is None else np.array(base, dtype=float)
        if self.base.shape != (4, 4) or not np.all(np.isfinite(self.base)):
            raise ValueError(f"base must be a finite 4x4 transform, got {base!r}")
        host, port, secure = rosbridge_address(url)
        roslibpy = _roslibpy()
        self._lock = threading.Lock()
        self._fresh = threading.Condition(self._lock)
        self._reading: JointStateReading | None = None
        self._received_at = -math.inf
        self._failure: str | None = None
        self._closing = False
        self.bad_states = 0
        """Joint states dropped for missing or malformed values."""
        self.last_bad_state = ""
        self.sent = 0
        """Messages sent to the arm's controllers (trajectories and gripper commands)."""
        self._motion_end = -math.inf
        self._finger_end = -math.inf
        self._gripper_target: float | None = None
        self.latch = latch
        self._unsubscribe: Callable[[], None] | None = None
        headers = None if token is None else {"Authorization": f"Bearer {token}"}
        self._ros = roslibpy.Ros(host=host, port=port, is_secure=secure, headers=headers)
        try:
            self._ros.run(timeout=profile.connect_timeout)
        except Exception as error:
            self._ros.close()
            raise ArmConnectionError(
                f"arm {namespace}: could not reach the rosbridge server at {url} within "
                f"{profile.connect_timeout:g} s ({error})"
            ) from None
        self._ros.on("close", self._on_close)
        self._states = roslibpy.Topic(
            self._ros, profile.topic(namespace, "joint_states"), JOINT_STATE, queue_length=1
        )
        self._trajectory = roslibpy.Topic(
            self._ros, profile.topic(namespace, "trajectory"), JOINT_TRAJECTORY
        )
        self._gripper = roslibpy.Topic(
            self._ros, profile.topic(namespace, "gripper"), FLOAT64_MULTI_ARRAY
        )
        self._trajectory.advertise()
        self._gripper.advertise()
        self._states.subscribe(self._on_state)
        if self.wait_for_state(-math.inf, profile.connect_timeout) is None:
            topic = profile.topic(namespace, "joint_states")
            self.close()
            raise ArmConnectionError(
                f"arm {namespace}: no joint state on {topic} within "
                f"{profile.connect_timeout:g} s"
                + (
                    f" (dropped {self.bad_states}: {self.last_bad_state})"
                    if self.bad_states
                    else ""
                )
            )
        self._unsubscribe = None if latch is None else latch.subscribe(self._on_stop)

    # -- the state stream ---------------------------------------------------------------

    def _on_state(self, msg: object) -> None:
        try:
            reading = parse_joint_state(msg, self.profile)
        except ValueError as error:
            with self._lock:
                self.bad_states += 1
                self.last_bad_state = str(error)
            return
        with self._fresh:
            if self._reading is not None and reading.stamp < self._reading.stamp:
                # stamps going back (a driver restarted): not fresh, so a stream that only
                # repeats the past goes quiet and stops the arm
                self.bad_states += 1
                self.last_bad_state = "a joint state older than the newest one"
                return
            self._reading = reading
            self._received_at = self.clock()
            self._fresh.notify_all()

    def _on_close(self, *_: object) -> None:
        with self._fresh:
            if not self._closing and self._failure is None:
                self._failure = (
                    f"arm {self.namespace}: the connection to {self.url} was lost; it could "
                    "not be told to stop (its driver stops an arm whose commander is gone)"
                )
            self._fresh.notify_all()

    def wait_for_state(self, after: float, timeout: float) -> JointStateReading | None:
        """The newest joint state once one stamped after ``after`` (s) has come, or None after
        ``timeout`` s (or on a failure)."""
        deadline = time.monotonic() + timeout
        with self._fresh:
            while self._failure is None:
                reading = self._reading
                if reading is not None and reading.stamp > after:
                    return reading
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._fresh.wait(left)
        return None

    def _current(self) -> JointStateReading:
        """The newest state, or ``ArmConnectionError`` (after stopping the arm, when the
        connection still holds) if the stream has failed or gone quiet."""
        with self._lock:
            failure, reading = self._failure, self._reading
            quiet = self.clock() - self._received_at
        if failure is None and (reading is None or quiet > self.profile.state_timeout):
            failure = (
                f"arm {self.namespace}: no joint state for {quiet:.3g} s (more than "
                f"{self.profile.state_timeout:g} s): the arm was told to stop"
            )
            self._send(self._trajectory, trajectory_message(self.profile.joints, None, 0.0))
            with self._lock:
                self._failure = self._failure or failure
        if failure is not None:
            raise ArmConnectionError(failure)
        assert reading is not None
        return reading

    def _on_stop(self, change: EStopTransition) -> None:
        if change.engaged:
            try:
                self.stop()
            except Exception as error:  # told to the caller at its next call
                log.error("arm %s: the emergency stop could not stop it: %s", self.namespace, error)

    def _obey(self) -> None:
        latch = self.latch
        if latch is not None and latch.engaged:
            source = latch.snapshot()["source"]
            raise ArmStoppedError(
                f"arm {self.namespace}: the emergency stop is engaged ({source}); "
                "a person releases it"
            )

    def _send(self, topic: Any, message: dict[str, Any]) -> None:
        topic.publish(_roslibpy().Message(message))
        with self._lock:
            self.sent += 1

    # -- ArmController ------------------------------------------------------------------

    def joint_positions(self) -> FloatArray:
        """Measured joint angles (rad), in the profile's joint order."""
        return self._current().q.copy()

    def gripper(self) -> float:
        """Measured opening of each finger (m), the mean of the finger joints."""
        return float(np.mean(self._current().fingers))

    def command_joints(self, q: npt.ArrayLike, duration: float) -> None:
        """Move to ``q`` in ``duration`` s, stretched to the profile's speed limits."""
        target, seconds = validate_joint_command(q, duration, self.arm)
        self._obey()
        reading = self._current()
        effective = max(seconds, max_joint_speed_duration(reading.q, target, self.arm))
        self._send(self._trajectory, trajectory_message(self.profile.joints, target, effective))
        with self._lock:
            self._motion_end = reading.stamp + effective

    def command_gripper(self, width: float) -> None:
        """Open each finger to ``width`` m (0 closes the gripper)."""
        value = validate_gripper_command(width, self.arm)
        self._obey()
        reading = self._current()
        travel = float(np.max(np.abs(reading.fingers - value))) / self.arm.finger_velocity
        self._send(self._gripper, gripper_message(value, len(self.profile.fingers)))
        with self._lock:
            self._finger_end = reading.stamp + travel
            self._gripper_target = value

    def stop(self) -> None:
        """Hold where the arm is: an empty trajectory first, whatever else has failed; then,
        if the fingers are travelling, hold them at their opening (fingers at rest keep their
        command, so a grip on a block keeps its squeeze)."""
        self._send(self._trajectory, trajectory_message(self.profile.joints, None, 0.0))
        reading = self._current()
        with self._lock:
            travelling = reading.stamp < self._finger_end
        if travelling or np.any(np.abs(reading.finger_speeds) > FINGER_SETTLED_SPEED):
            width = float(np.clip(np.mean(reading.fingers), 0.0, self.arm.finger_max))
            self._send(self._gripper, gripper_message(width, len(self.profile.fingers)))
            with self._lock:
                self._gripper_target = width
        with self._lock:
            self._motion_end = self._finger_end = reading.stamp

    def is_moving(self) -> bool:
        """Whether a commanded motion's duration has not passed, or a joint or finger still
        moves faster than its settled speed."""
        reading = self._current()
        with self._lock:
            commanded = reading.stamp < max(self._motion_end, self._finger_end)
        return bool(
            commanded
            or np.any(np.abs(reading.dq) > SETTLED_SPEED)
            or np.any(np.abs(reading.finger_speeds) > FINGER_SETTLED_SPEED)
        )

    def end_effector_position(self) -> FloatArray:
        """Tool centre point in the table frame (m), by forward kinematics from ``base``."""
        return end_effector_position(self.joint_positions(), self.arm, self.base)

    # -- lifetime -----------------------------------------------------------------------

    @property
    def failure(self) -> str | None:
        """Why the controller stopped working, if it has."""
        with self._lock:
            return self._failure

    def close(self) -> None:
        """Disconnect. The arm's driver sees its commander go (the simulated one holds)."""
        with self._lock:
            self._closing = True
        if self._unsubscribe is not None:
            self._unsubscribe()
            self._unsubscribe = None
        # Only the connection: the server drops a gone client's subscriptions and topics
        # itself (roslibpy's own unsubscribe would race the close on its reactor).
        with contextlib.suppress(Exception):  # already gone: nothing to release
            self._ros.close()

    def __enter__(self) -> RosArmController:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
