"""The topic table of the rosbridge gateway and the ROS message shapes it speaks.

Bus payloads are JSON bytes (``cobench.runtime.codec``); rosbridge clients see ROS messages as
JSON objects. This module says which bus topics are bridged, with which ROS type and which
delivery policy (docs/web.md), and converts between the two:

- ``std_msgs/String``: ``{"data": <the bus payload as text>}``, both ways;
- ``std_msgs/Bool``: exactly ``{"data": true}`` or ``{"data": false}``, both ways, the bus
  payload being the same JSON (the emergency stop's ``/emergency_stop``);
- ``geometry_msgs/PointStamped``: ``{"header": {"stamp": {"sec", "nanosec"}, "frame_id"},
  "point": {"x", "y", "z"}}``; extra bus fields (``confidence``, ``stale``) are left out, and a
  client's message must have exactly these fields, with finite coordinates;
- the typed topics (``/joint_states``, ``/tf``, the force's marker and ellipse, the typed
  decision and task tree): their bus payload already is the ROS 2 message's JSON form (see
  ``cobench.runtime.recording.shapes``), so it goes to clients as it is, as its own type
  (``sensor_msgs/JointState``, ``tf2_msgs/TFMessage``, ``visualization_msgs/MarkerArray``,
  ``cobench_msgs/Decision``, ``TaskTree``, ``Ellipse``). Clients only subscribe to these.
"""

from __future__ import annotations

import base64
import math
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import msgspec

from cobench.runtime.codec import MessageError
from cobench.runtime.names import check_name
from cobench.runtime.nodes.messages import Point, PointStamped, PointStampedPayload, ros_defaults
from cobench.runtime.recording.topics import (
    DECISION_MSG_TOPIC,
    ELLIPSE_TOPIC,
    FORCE_MARKER_TOPIC,
    INTENT_TOPIC,
    JOINT_STATES_TOPIC,
    MODE_REQUEST_TOPIC,
    ROBOT_MODE_TOPIC,
    TASK_TREE_MSG_TOPIC,
    TF_TOPIC,
)
from cobench.runtime.rosbridge.arm_messages import (
    float64_multi_array_from_ros,
    joint_trajectory_from_ros,
)

STRING = "std_msgs/String"
"""A text message: ``{"data": str}``."""

BOOL = "std_msgs/Bool"
"""A truth value: ``{"data": bool}``."""

POINT_STAMPED = "geometry_msgs/PointStamped"
"""A point with a header: ``{"header": {"stamp", "frame_id"}, "point": {"x", "y", "z"}}``."""

JOINT_STATE = "sensor_msgs/JointState"
TF_MESSAGE = "tf2_msgs/TFMessage"
MARKER_ARRAY = "visualization_msgs/MarkerArray"
DECISION = "cobench_msgs/Decision"
TASK_TREE = "cobench_msgs/TaskTree"
ELLIPSE = "cobench_msgs/Ellipse"
TYPED = (JOINT_STATE, TF_MESSAGE, MARKER_ARRAY, DECISION, TASK_TREE, ELLIPSE)
"""Types whose bus payload is the message's JSON form, bridged as it is."""

JOINT_TRAJECTORY = "trajectory_msgs/JointTrajectory"
"""A ros2_control JointTrajectoryController's command, from clients (``arm_messages``)."""

FLOAT64_MULTI_ARRAY = "std_msgs/Float64MultiArray"
"""A forward command controller's command (a gripper's), from clients."""

POINT_CLOUD2 = "sensor_msgs/PointCloud2"
"""The Kinect's cloud as ROS has it (x, y, z and packed rgb; ``data`` in base64, as rosbridge
writes ``uint8[]``), for a client that asks for it instead of the JSON text."""

_ROS2_TYPE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)/msg/([A-Za-z_][A-Za-z0-9_]*)$")


def canonical_type(name: str) -> str:
    """``pkg/Name`` for both ROS 1 (``std_msgs/String``) and ROS 2 (``std_msgs/msg/String``)."""
    match = _ROS2_TYPE.match(name.strip())
    return f"{match[1]}/{match[2]}" if match else name.strip()


# -- conversions ---------------------------------------------------------------------------


class _String(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    data: str


_encoder = msgspec.json.Encoder()


def _finite_point(point: Point, where: str) -> None:
    for axis in ("x", "y", "z"):
        value = getattr(point, axis)
        if not math.isfinite(value):
            raise MessageError(f"{where}: point.{axis} must be a finite number (m), got {value!r}")


def _string_to_ros(payload: bytes) -> dict[str, Any]:
    return {"data": payload.decode("utf-8", errors="replace")}


def _string_from_ros(msg: object) -> bytes:
    try:
        message = msgspec.convert(msg, _String, strict=True)
    except msgspec.ValidationError as error:
        raise MessageError(
            f'not a std_msgs/String ({error}); expected {{"data": "<text>"}}'
        ) from None
    return message.data.encode("utf-8")


class _Bool(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    data: bool


_BOOL_SHAPE = '{"data": true} or {"data": false}'


def _bool_to_ros(payload: bytes) -> dict[str, Any]:
    try:
        message = msgspec.json.decode(payload, type=_Bool)
    except (msgspec.ValidationError, msgspec.DecodeError) as error:
        raise MessageError(
            f"bus payload is not a std_msgs/Bool ({error}); expected {_BOOL_SHAPE}"
        ) from None
    return {"data": message.data}


def _bool_from_ros(msg: object) -> bytes:
    try:
        message = msgspec.convert(msg, _Bool, strict=True)
    except msgspec.ValidationError as error:
        raise MessageError(f"not a std_msgs/Bool ({error}); expected {_BOOL_SHAPE}") from None
    return _encoder.encode(message)


def _point_stamped_to_ros(payload: bytes) -> dict[str, Any]:
    try:
        message = msgspec.json.decode(payload, type=PointStampedPayload)
    except (msgspec.ValidationError, msgspec.DecodeError) as error:
        raise MessageError(f"bus payload is not a PointStamped: {error}") from None
    _finite_point(message.point, "bus payload")
    return {
        "header": msgspec.to_builtins(message.header),
        "point": msgspec.to_builtins(message.point),
    }


_POINT_STAMPED_SHAPE = (
    '{"header": {"stamp": {"sec": int, "nanosec": int}, "frame_id": str}, '
    '"point": {"x": float, "y": float, "z": float}}'
)


def _point_stamped_from_ros(msg: object) -> bytes:
    if isinstance(msg, dict) and "header" in msg:
        msg = {**msg, "header": ros_defaults(msg["header"])}
    try:
        message = msgspec.convert(msg, PointStamped, strict=True)
    except msgspec.ValidationError as error:
        raise MessageError(
            f"not a geometry_msgs/PointStamped ({error}); expected {_POINT_STAMPED_SHAPE} "
            "with finite x, y, z"
        ) from None
    _finite_point(message.point, "not a geometry_msgs/PointStamped")
    return _encoder.encode(message)


def _typed_to_ros(payload: bytes) -> dict[str, Any]:
    try:
        message = msgspec.json.decode(payload)
    except msgspec.DecodeError as error:
        raise MessageError(f"not a JSON message: {error}") from None
    if not isinstance(message, dict):
        raise MessageError(f"expected a JSON object, got {type(message).__name__}")
    return message


def _point_cloud2_to_ros(payload: bytes) -> dict[str, Any]:
    from cobench.runtime.recording.rostypes import POINT_CLOUD2 as ROS2_NAME
    from cobench.runtime.recording.rostypes import deserialize, point_cloud2

    cloud = deserialize(point_cloud2(payload).data, ROS2_NAME)
    stamp = cloud.header.stamp
    return {
        "header": {
            "stamp": {"sec": stamp.sec, "nanosec": stamp.nanosec},
            "frame_id": cloud.header.frame_id,
        },
        "height": cloud.height,
        "width": cloud.width,
        "fields": [
            {"name": f.name, "offset": f.offset, "datatype": f.datatype, "count": f.count}
            for f in cloud.fields
        ],
        "is_bigendian": cloud.is_bigendian,
        "point_step": cloud.point_step,
        "row_step": cloud.row_step,
        "data": base64.b64encode(cloud.data.tobytes()).decode("ascii"),
        "is_dense": cloud.is_dense,
    }


def _subscribe_only(msg: object) -> bytes:
    raise MessageError("this topic goes from cobench to clients only: subscribe to it")


@dataclass(frozen=True, slots=True)
class _Converter:
    to_ros: Callable[[bytes], dict[str, Any]]
    from_ros: Callable[[object], bytes]


CONVERTERS: dict[str, _Converter] = {
    STRING: _Converter(_string_to_ros, _string_from_ros),
    POINT_STAMPED: _Converter(_point_stamped_to_ros, _point_stamped_from_ros),
    BOOL: _Converter(_bool_to_ros, _bool_from_ros),
    **{name: _Converter(_typed_to_ros, _subscribe_only) for name in TYPED},
    POINT_CLOUD2: _Converter(_point_cloud2_to_ros, _subscribe_only),
    JOINT_TRAJECTORY: _Converter(_typed_to_ros, joint_trajectory_from_ros),
    FLOAT64_MULTI_ARRAY: _Converter(_typed_to_ros, float64_multi_array_from_ros),
}


def to_ros(type: str, payload: bytes) -> dict[str, Any]:
    """The ROS message (as a JSON object) of a bus payload; ``MessageError`` if it does not fit."""
    return CONVERTERS[canonical_type(type)].to_ros(payload)


def from_ros(type: str, msg: object) -> bytes:
    """The bus payload of a client's ROS message; ``MessageError`` saying what is expected."""
    return CONVERTERS[canonical_type(type)].from_ros(msg)


# -- the topic table ----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TopicSpec:
    """One row of the topic table.

    Attributes:
        name: the topic, or with ``family=True`` the prefix of a family of topics
            (``/social_force`` stands for every ``/social_force/<agent>``).
        type: the ROS message type clients see (``std_msgs/String``).
        reliable: never dropped: a client too slow to take these is disconnected instead
            (task tree state and events, scenario events); otherwise the topic is visual and a
            slow client loses its oldest messages. For a topic clients publish to: their
            messages go on the bus reliably, never as a lossy stream (the emergency stop).
        family: ``name`` is a prefix; any valid topic name below it matches.
        latched: the gateway keeps the last message and gives it to each new subscriber (as a
            ROS latched / transient-local topic does), so a page opened late still sees the
            current state.
        also: other types a client may subscribe to the topic as (its messages converted to
            that type instead): the Kinect's JSON text also as ``sensor_msgs/PointCloud2``.
    """

    name: str
    type: str
    reliable: bool = False
    family: bool = False
    latched: bool = False
    also: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        check_name(self.name)
        if self.latched and self.family:
            raise ValueError(f"topic family {self.name}/<name> cannot be latched")
        for type in (self.type, *self.also):
            if canonical_type(type) not in CONVERTERS:
                raise ValueError(
                    f"topic {self.name}: type {type!r} is not supported; "
                    f"expected one of {sorted(CONVERTERS)}"
                )

    @property
    def types(self) -> tuple[str, ...]:
        """Every type a client may subscribe as, the topic's own first."""
        return (self.type, *self.also)

    def type_for(self, given: str) -> str | None:
        """Which of :attr:`types` ``given`` names (``pkg/msg/Name`` or ``pkg/Name``), if any."""
        wanted = canonical_type(given)
        return next((t for t in self.types if canonical_type(t) == wanted), None)

    def matches(self, topic: str) -> bool:
        """Whether ``topic`` (already a valid name) is this topic or a member of this family."""
        if self.family:
            return topic.startswith(self.name + "/")
        return topic == self.name

    @property
    def label(self) -> str:
        """How the topic is named in messages: ``/social_force/<name>`` for a family."""
        return f"{self.name}/<name>" if self.family else self.name


def find_topic(specs: Iterable[TopicSpec], topic: str) -> TopicSpec | None:
    """The row of ``specs`` that ``topic`` belongs to, if any."""
    for spec in specs:
        if spec.matches(topic):
            return spec
    return None


DEFAULT_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec("/task_tree/state", STRING, reliable=True, latched=True),
    TopicSpec("/task_tree/events", STRING, reliable=True),
    TopicSpec("/hand/position", POINT_STAMPED),
    TopicSpec(JOINT_STATES_TOPIC, JOINT_STATE),
    TopicSpec(TF_TOPIC, TF_MESSAGE),
    TopicSpec(FORCE_MARKER_TOPIC, MARKER_ARRAY),  # before the family that holds it
    TopicSpec(ELLIPSE_TOPIC, ELLIPSE),
    TopicSpec(DECISION_MSG_TOPIC, DECISION),
    TopicSpec(TASK_TREE_MSG_TOPIC, TASK_TREE, reliable=True, latched=True),
    TopicSpec("/social_force", STRING, family=True),
    TopicSpec("/planner/decision", STRING),
    TopicSpec("/planner/status", STRING, reliable=True),
    TopicSpec(INTENT_TOPIC, STRING),
    TopicSpec("/workbench/state", STRING),
    TopicSpec("/scenario/events", STRING, reliable=True),
    TopicSpec("/emergency_stop/state", STRING, reliable=True, latched=True),
    TopicSpec(ROBOT_MODE_TOPIC, STRING, reliable=True, latched=True),
    TopicSpec("/kinect/points", STRING, also=(POINT_CLOUD2,)),
)
"""The topics bridged from the bus to clients (docs/web.md)."""

CLIENT_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec("/hand/command", POINT_STAMPED),
    # reliable: put on the bus without ever being dropped (a stop is never lossy)
    TopicSpec("/emergency_stop", BOOL, reliable=True),
    TopicSpec("/emergency_stop/release", STRING, reliable=True),
    TopicSpec(MODE_REQUEST_TOPIC, STRING, reliable=True),
)
"""The topics clients may publish to: the virtual hand, dragged in the browser, the
emergency stop, engaged and released (by a person's name) from the pages, and the tablet's
choice of the robot's mode."""
