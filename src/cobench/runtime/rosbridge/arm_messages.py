"""The ROS messages that command a ros2_control arm, as the rosbridge gateway takes them from
clients: ``trajectory_msgs/JointTrajectory`` (a JointTrajectoryController's topic) and
``std_msgs/Float64MultiArray`` (a forward command controller's, e.g. a gripper).

Each is checked strictly as it comes in (the fields ROS 2 gives them, with its defaults for
what a client left out; finite numbers; consistent lengths), so an arm node behind the
gateway gets only well-formed messages, as msgspec structs or as the JSON bus payload they
become. Whether the joints and limits fit the arm is the arm's node's check.
"""

from __future__ import annotations

import math
from typing import TypeVar

import msgspec

from cobench.runtime.codec import MessageError
from cobench.runtime.nodes.messages import Header, Time, ros_defaults

__all__ = [
    "Duration",
    "Float64MultiArray",
    "JointTrajectory",
    "JointTrajectoryPoint",
    "decode_float64_multi_array",
    "decode_joint_trajectory",
    "float64_multi_array_from_ros",
    "joint_trajectory_from_ros",
]


class Duration(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``builtin_interfaces/Duration``."""

    sec: int = 0
    nanosec: int = 0

    @property
    def seconds(self) -> float:
        return self.sec + self.nanosec * 1e-9


class JointTrajectoryPoint(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``trajectory_msgs/JointTrajectoryPoint``."""

    positions: list[float] = msgspec.field(default_factory=list)
    velocities: list[float] = msgspec.field(default_factory=list)
    accelerations: list[float] = msgspec.field(default_factory=list)
    effort: list[float] = msgspec.field(default_factory=list)
    time_from_start: Duration = Duration()


class JointTrajectory(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``trajectory_msgs/JointTrajectory``: no points means stop and hold."""

    joint_names: list[str]
    header: Header = Header(Time(0, 0), "")
    points: list[JointTrajectoryPoint] = msgspec.field(default_factory=list)


class MultiArrayDimension(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    label: str = ""
    size: int = 0
    stride: int = 0


class MultiArrayLayout(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    dim: list[MultiArrayDimension] = msgspec.field(default_factory=list)
    data_offset: int = 0


class Float64MultiArray(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``std_msgs/Float64MultiArray``."""

    layout: MultiArrayLayout = MultiArrayLayout()
    data: list[float] = msgspec.field(default_factory=list)


_encoder = msgspec.json.Encoder()

_TRAJECTORY_SHAPE = (
    '{"header": {...}, "joint_names": [str], "points": [{"positions": [float], '
    '"time_from_start": {"sec": int, "nanosec": int}}]}'
)


def _check_trajectory(message: JointTrajectory) -> JointTrajectory:
    joints = len(message.joint_names)
    if len(set(message.joint_names)) != joints:
        raise MessageError(f"joint_names must be distinct, got {message.joint_names}")
    previous = -math.inf
    for k, point in enumerate(message.points):
        if len(point.positions) != joints:
            raise MessageError(
                f"points[{k}] has {len(point.positions)} positions for {joints} joint names"
            )
        for name in ("positions", "velocities", "accelerations", "effort"):
            values = getattr(point, name)
            if values and len(values) != joints:
                raise MessageError(f"points[{k}].{name} must be empty or have {joints} values")
            if not all(math.isfinite(v) for v in values):
                raise MessageError(f"points[{k}].{name} must be finite numbers")
        stamp = point.time_from_start
        if stamp.sec < 0 or not 0 <= stamp.nanosec < 1_000_000_000:
            raise MessageError(f"points[{k}].time_from_start must be >= 0, got {stamp}")
        if stamp.seconds < previous:
            raise MessageError(f"points[{k}].time_from_start goes back in time")
        previous = stamp.seconds
    return message


T = TypeVar("T")


def _converted(msg: object, kind: type[T], what: str, shape: str) -> T:
    if isinstance(msg, dict) and "header" in msg:
        msg = {**msg, "header": ros_defaults(msg["header"])}
    try:
        return msgspec.convert(msg, kind, strict=True)
    except msgspec.ValidationError as error:
        raise MessageError(f"not a {what} ({error}); expected {shape}") from None


def joint_trajectory_from_ros(msg: object) -> bytes:
    """The bus payload of a client's ``JointTrajectory``; ``MessageError`` saying what is wrong."""
    return _encoder.encode(
        _check_trajectory(
            _converted(msg, JointTrajectory, "trajectory_msgs/JointTrajectory", _TRAJECTORY_SHAPE)
        )
    )


def float64_multi_array_from_ros(msg: object) -> bytes:
    """The bus payload of a client's ``Float64MultiArray``; ``MessageError`` if malformed."""
    message = _converted(
        msg, Float64MultiArray, "std_msgs/Float64MultiArray", '{"layout": {...}, "data": [float]}'
    )
    if not all(math.isfinite(v) for v in message.data):
        raise MessageError("Float64MultiArray data must be finite numbers")
    return _encoder.encode(message)


def decode_joint_trajectory(payload: bytes) -> JointTrajectory:
    """A bus payload back as a checked ``JointTrajectory``; ``MessageError`` if it is not one."""
    try:
        return _check_trajectory(msgspec.json.decode(payload, type=JointTrajectory))
    except (msgspec.ValidationError, msgspec.DecodeError) as error:
        raise MessageError(f"not a trajectory_msgs/JointTrajectory: {error}") from None


def decode_float64_multi_array(payload: bytes) -> Float64MultiArray:
    """A bus payload back as a ``Float64MultiArray``; ``MessageError`` if it is not one."""
    try:
        message = msgspec.json.decode(payload, type=Float64MultiArray)
    except (msgspec.ValidationError, msgspec.DecodeError) as error:
        raise MessageError(f"not a std_msgs/Float64MultiArray: {error}") from None
    if not all(math.isfinite(v) for v in message.data):
        raise MessageError("Float64MultiArray data must be finite numbers")
    return message
