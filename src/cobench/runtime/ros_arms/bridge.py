"""Simulated arms exposed as a ros2_control arm is: the same topics, on a bus behind a
rosbridge gateway, so that ``RosArmController`` drives them exactly as it drives real ones.

Per arm namespace (``/arm_1``), with the names and limits of a
:class:`~cobench.hardware.profile.RosArmProfile`:

- ``<ns>/joint_states`` (``sensor_msgs/JointState``) out: every joint and finger, position and
  velocity, stamped with the simulated time (:meth:`RosArmBridge.publish_states`);
- ``<ns>/arm_controller/joint_trajectory`` in, as a JointTrajectoryController takes it: the
  joints named in any order (all of them), points played one after another as straight
  joint-space segments, each over its share of ``time_from_start`` stretched to the speed
  limits as the simulated arm does (the next starts at the first step after the one before
  has ended, so a stretched segment delays the points after it); an empty trajectory stops
  and holds;
- ``<ns>/gripper_controller/commands`` in: one opening per finger (the same for each).

A command that names a joint the arm does not have, misses one, or goes beyond the profile's
limits is refused whole, logged with the reason and counted in :attr:`RosArmBridge.refused`:
nothing moves. Commands arrive on the bus's threads and are only queued there; the simulation's
own thread plays them (:meth:`RosArmBridge.apply`) between physics steps, so the simulator is
never touched from two threads. A client that goes while it commands an arm (its trajectory
topic advertised) leaves that arm holding where it is.

Given an emergency stop latch (:class:`~cobench.robot.estop.EStopLatch`), the bridge obeys
it at every :meth:`RosArmBridge.apply`: a new engagement stops every arm and drops the
trajectories playing, and while it holds every command is refused ("the emergency stop is
engaged") and nothing moves, until a person releases it.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import msgspec
import numpy as np
from numpy.typing import NDArray

from cobench.hardware.profile import RosArmProfile
from cobench.robot.controller import validate_gripper_command, validate_joint_command
from cobench.robot.estop import EStopLatch
from cobench.runtime.bus import Bus, Subscription
from cobench.runtime.codec import MessageError
from cobench.runtime.nodes.messages import Time
from cobench.runtime.rosbridge.arm_messages import (
    JointTrajectory,
    decode_float64_multi_array,
    decode_joint_trajectory,
)
from cobench.runtime.rosbridge.messages import (
    FLOAT64_MULTI_ARRAY,
    JOINT_STATE,
    JOINT_TRAJECTORY,
    TopicSpec,
)

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


class DrivenArm(Protocol):
    """What the bridge needs of a simulated arm (``SimArmController`` is one)."""

    def joint_positions(self) -> FloatArray: ...
    def joint_velocities(self) -> FloatArray: ...
    def fingers(self) -> tuple[FloatArray, FloatArray]: ...
    def command_joints(self, q: FloatArray, duration: float) -> None: ...
    @property
    def trajectory_duration(self) -> float: ...
    def command_gripper(self, width: float) -> None: ...
    def stop(self) -> None: ...


@dataclass(slots=True)
class _Lane:
    """One arm: its queued commands and the segments of the trajectory playing."""

    arm: DrivenArm
    inbox: deque[tuple[str, object]] = field(default_factory=deque)
    segments: deque[tuple[FloatArray, float]] = field(default_factory=deque)
    """The trajectory's later points: (target, duration), each started when the one before
    it ends."""
    segment_end: float = 0.0


class RosArmBridge:
    """Plays the ROS commands of ``arms`` (namespace to arm) that arrive on ``bus``.

    Args:
        bus: where the gateway publishes the clients' commands and takes the joint states.
        arms: the arms by namespace (``/arm_1``).
        profile: the names, limits and topics of each.
        latch: the emergency stop the arms obey (None: none).
    """

    def __init__(
        self,
        bus: Bus,
        arms: Mapping[str, DrivenArm],
        profile: RosArmProfile,
        *,
        latch: EStopLatch | None = None,
    ) -> None:
        self.bus, self.profile, self.latch = bus, profile, latch
        self._stops_applied = 0 if latch is None else latch.engagements
        self.stopped_at: list[float] = []
        """``time.perf_counter()`` when each engagement of the stop was applied to the arms
        (the emergency stop's latency benchmark reads it)."""
        self._lanes = {namespace.rstrip("/"): _Lane(arm) for namespace, arm in arms.items()}
        self._lock = threading.Lock()
        self.received = 0
        """Commands taken from the bus (well-formed or not)."""
        self.refused: list[str] = []
        """Why each refused command was refused, oldest first."""
        self.departures = 0
        """Arms held because their commanding client went (played by :meth:`apply`)."""
        self._subscriptions: list[Subscription] = []
        for namespace in self._lanes:
            for kind in ("trajectory", "gripper"):
                topic = profile.topic(namespace, kind)
                self._subscriptions.append(bus.subscribe(topic, self._taker(namespace, kind)))

    # -- the topics, for the gateway ----------------------------------------------------

    def topic_specs(self) -> tuple[tuple[TopicSpec, ...], tuple[TopicSpec, ...]]:
        """What the gateway bridges: (the joint states clients subscribe to, the controller
        topics clients publish to)."""
        profile = self.profile
        states = tuple(
            # latched: a client that subscribes gets the newest state at once, even from an
            # arm side that publishes only when its simulation steps (in lockstep)
            TopicSpec(profile.topic(ns, "joint_states"), JOINT_STATE, latched=True)
            for ns in self._lanes
        )
        commands = tuple(
            spec
            for ns in self._lanes
            for spec in (
                TopicSpec(profile.topic(ns, "trajectory"), JOINT_TRAJECTORY, reliable=True),
                TopicSpec(profile.topic(ns, "gripper"), FLOAT64_MULTI_ARRAY, reliable=True),
            )
        )
        return states, commands

    def client_gone(self, advertised: Iterable[str]) -> None:
        """A client went: hold each arm whose trajectory topic it had advertised."""
        gone = set(advertised)
        for namespace, lane in self._lanes.items():
            if self.profile.topic(namespace, "trajectory") in gone:
                with self._lock:
                    lane.inbox.append(("gone", None))

    # -- commands in --------------------------------------------------------------------

    def _taker(self, namespace: str, kind: str):  # type: ignore[no-untyped-def]
        def take(payload: bytes) -> None:  # on the bus's thread: only queue
            with self._lock:
                self.received += 1
                self._lanes[namespace].inbox.append((kind, payload))

        return take

    def apply(self, now: float) -> None:
        """Play what arrived, and start each trajectory's next segment that is due at the
        simulated time ``now``. Call it from the simulation's thread, between steps."""
        stopped = self._obey_the_stop()
        for namespace, lane in self._lanes.items():
            while True:
                with self._lock:
                    if not lane.inbox:
                        break
                    kind, payload = lane.inbox.popleft()
                try:
                    if stopped and kind != "gone":
                        raise ValueError(
                            "refused: the emergency stop is engaged; a person releases it"
                        )
                    self._play(namespace, lane, kind, payload, now)
                except (MessageError, ValueError) as error:
                    reason = f"{namespace} {kind}: {error}"
                    log.warning("refused a command: %s", reason)
                    with self._lock:
                        self.refused.append(reason)
            if lane.segments and now >= lane.segment_end and not stopped:
                target, duration = lane.segments.popleft()
                lane.arm.command_joints(target, duration)
                # the segment as played: stretched to the speed limits where it had to be
                lane.segment_end = now + lane.arm.trajectory_duration

    def _obey_the_stop(self) -> bool:
        """Stop every arm on a new engagement of the latch; whether the stop holds."""
        latch = self.latch
        if latch is None:
            return False
        engagements = latch.engagements
        if engagements != self._stops_applied:
            self._stops_applied = engagements
            for lane in self._lanes.values():
                lane.segments.clear()
                lane.arm.stop()
            self.stopped_at.append(time.perf_counter())
        return latch.engaged

    def _play(self, namespace: str, lane: _Lane, kind: str, payload: object, now: float) -> None:
        if kind == "gone":
            lane.segments.clear()
            lane.arm.stop()
            self.departures += 1
            log.warning("%s: its commanding client went; holding where it is", namespace)
            return
        assert isinstance(payload, bytes)
        if kind == "gripper":
            data = decode_float64_multi_array(payload).data
            fingers = self.profile.fingers
            if len(data) != len(fingers) or max(data) - min(data) > 1e-9:
                raise ValueError(
                    f"expected the same opening for each of {', '.join(fingers)}, got {data}"
                )
            lane.arm.command_gripper(validate_gripper_command(data[0], self.profile.arm))
            return
        points = self._trajectory(decode_joint_trajectory(payload))
        lane.segments.clear()
        if not points:
            lane.arm.stop()
            return
        previous = 0.0
        for k, (target, at) in enumerate(points):
            if k == 0:
                lane.arm.command_joints(target, at)
                lane.segment_end = now + lane.arm.trajectory_duration
            else:
                lane.segments.append((target, at - previous))
            previous = at

    def _trajectory(self, message: JointTrajectory) -> list[tuple[FloatArray, float]]:
        """Each point as (positions in the profile's joint order, time from start), every
        one checked against the profile before any is played."""
        wanted = self.profile.joints
        unknown = [n for n in message.joint_names if n not in wanted]
        if unknown:
            raise ValueError(
                f"the arm has no joint {', '.join(unknown)}; its joints are {', '.join(wanted)}"
            )
        missing = [n for n in wanted if n not in message.joint_names]
        if missing:
            raise ValueError(f"the trajectory does not name {', '.join(missing)}")
        order = [message.joint_names.index(n) for n in wanted]
        points = []
        for point in message.points:
            q = np.array([point.positions[k] for k in order])
            target, at = validate_joint_command(q, point.time_from_start.seconds, self.profile.arm)
            points.append((target, at))
        return points

    # -- states out ---------------------------------------------------------------------

    def publish_states(self, now: float) -> None:
        """Each arm's joint state at the simulated time ``now`` on its ``joint_states``."""
        stamp = Time.from_seconds(now)
        names = [*self.profile.joints, *self.profile.fingers]
        for namespace, lane in self._lanes.items():
            finger_q, finger_dq = lane.arm.fingers()
            message = {
                "header": {"stamp": {"sec": stamp.sec, "nanosec": stamp.nanosec}, "frame_id": ""},
                "name": names,
                "position": [*lane.arm.joint_positions().tolist(), *finger_q.tolist()],
                "velocity": [*lane.arm.joint_velocities().tolist(), *finger_dq.tolist()],
                "effort": [],
            }
            self.bus.publish(
                self.profile.topic(namespace, "joint_states"), msgspec.json.encode(message)
            )

    def close(self) -> None:
        """Stop taking commands."""
        for subscription in self._subscriptions:
            subscription.close()
        self._subscriptions.clear()
