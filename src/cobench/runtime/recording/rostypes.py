"""ROS 2 types for the recorder: a bus payload (JSON) as a typed message, in CDR by rosbags.

A bus payload is JSON (``cobench.runtime.codec``). Where a topic carries a ROS 2 message, its
payload is that message's JSON form, the way rosbridge writes one: an object per message, a
key per field, arrays as JSON arrays, ``{"sec", "nanosec"}`` stamps. :func:`from_json` checks
it field by field against the type's definition in the typestore and builds the typed
message; ``rosbags`` serializes it (CDR, what ROS 2's middlewares and ``ros2 bag`` write) and
writes its message definition for the MCAP schema (``ros2msg``), so Foxglove, ``ros2 bag`` and
``rosbags`` decode the file without cobench.

The typestore is ROS 2 Humble's standard types plus cobench's own (``cobench_msgs``, the
``.msg`` files shipped in ``cobench/data/msg``). Every field must be there; keys that are no
field are ignored (a ``HandPosition`` is a ``PointStamped`` with ``confidence`` and ``stale``).
A payload that does not fit raises ``MessageError`` naming the field, what it must be and what
it was.

``sensor_msgs/msg/PointCloud2`` is the one exception: the Kinect topic carries
``{"t", "points", "colors"}`` (compact for the pages), and :func:`point_cloud2` packs it.

``rosbags`` is imported when a type is first used, so the rest of cobench imports without it.
"""

from __future__ import annotations

import functools
import importlib
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from typing import Any

import msgspec
import numpy as np

from cobench.runtime.codec import MessageError, decode
from cobench.runtime.nodes.messages import NANOSECONDS, Time

POINT_STAMPED = "geometry_msgs/msg/PointStamped"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
JOINT_STATE = "sensor_msgs/msg/JointState"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
DECISION = "cobench_msgs/msg/Decision"
TASK_TREE = "cobench_msgs/msg/TaskTree"
ELLIPSE = "cobench_msgs/msg/Ellipse"

INSTALL_HINT = "recording ROS 2 types needs the rosbags package: pip install 'rosbags>=0.11'"

MAX_PAYLOAD_BYTES = 64 << 20
"""Largest typed payload converted (a Kinect cloud is a few hundred kB)."""

_STAMPS = ("builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration")
_INT_RANGES = {
    "int8": (-(2**7), 2**7),
    "uint8": (0, 2**8),
    "byte": (0, 2**8),
    "char": (0, 2**8),
    "int16": (-(2**15), 2**15),
    "uint16": (0, 2**16),
    "int32": (-(2**31), 2**31),
    "uint32": (0, 2**32),
    "int64": (-(2**63), 2**63),
    "uint64": (0, 2**64),
}
_DTYPES = {name: np.dtype(name) for name in _INT_RANGES if name not in ("byte", "char")}
_DTYPES |= {"byte": np.dtype("uint8"), "char": np.dtype("uint8")}
_DTYPES |= {"float32": np.dtype("float32"), "float64": np.dtype("float64"), "bool": np.dtype(bool)}
_FLOAT32_MAX = float(np.finfo(np.float32).max)
_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4
"""``rosbags.interfaces.Nodetype``: how a field's type is described in the typestore."""


def _rosbags_typesys() -> Any:
    try:
        return importlib.import_module("rosbags.typesys")
    except ImportError as error:
        raise ImportError(f"{INSTALL_HINT} ({error})") from error


def message_folders() -> list[tuple[str, Any]]:
    """``(package, folder)`` of every ``.msg`` package cobench ships (``cobench/data/msg``)."""
    root = resources.files("cobench.data").joinpath("msg")
    return sorted(
        (package.name, package.joinpath("msg"))
        for package in root.iterdir()
        if package.is_dir() and package.joinpath("msg").is_dir()
    )


@functools.cache
def typestore() -> Any:
    """ROS 2 Humble's standard types and cobench's own, in one ``rosbags`` typestore."""
    typesys = _rosbags_typesys()
    store = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for package, folder in message_folders():
        for entry in sorted(folder.iterdir(), key=lambda e: e.name):
            if entry.name.endswith(".msg"):
                name = f"{package}/msg/{entry.name.removesuffix('.msg')}"
                types.update(typesys.get_types_from_msg(entry.read_text("utf-8"), name))
    store.register(types)
    return store


@functools.cache
def message_definition(typename: str) -> str:
    """The full ``ros2msg`` definition of ``typename``, its dependencies appended."""
    text, _md5 = typestore().generate_msgdef(typename, ros_version=2)
    return str(text)


@dataclass(frozen=True, slots=True)
class RosMessage:
    """One bus payload as a ROS 2 message: its CDR bytes and its stamp (ns, >= 0; ``None``
    when the message has no stamp of its own)."""

    data: bytes
    stamp_ns: int | None


@dataclass(frozen=True, slots=True)
class RosType:
    """A ROS 2 type a topic is recorded as: its name and how a payload becomes one."""

    name: str
    convert: Callable[[bytes], RosMessage]

    @property
    def msgdef(self) -> str:
        """The type's ``ros2msg`` definition (the MCAP schema)."""
        return message_definition(self.name)


def json_type(typename: str) -> RosType:
    """The ROS type of a topic whose payloads are ``typename``'s JSON form."""
    return RosType(typename, functools.partial(from_payload, typename))


def from_payload(typename: str, payload: bytes) -> RosMessage:
    """A JSON payload shaped like ``typename``, in CDR; ``MessageError`` if it does not fit."""
    try:
        value = decode(payload, max_bytes=MAX_PAYLOAD_BYTES)
    except MessageError as error:
        raise MessageError(f"not a {typename}: {error}") from None
    return serialize(from_json(typename, value), typename)


def serialize(message: Any, typename: str) -> RosMessage:
    """``message`` (a ``typename`` of the typestore) in CDR, with its stamp; ``MessageError``
    if a value does not fit its field's width (the serializer's own errors, named)."""
    try:
        data = bytes(typestore().serialize_cdr(message, typename))
    except (struct.error, OverflowError, ValueError, TypeError) as error:
        raise MessageError(f"not a {typename}: a value does not fit its field ({error})") from None
    return RosMessage(data, stamp_ns(message))


def deserialize(data: bytes, typename: str) -> Any:
    """The ``typename`` message in the CDR ``data`` (for tests and readers)."""
    return typestore().deserialize_cdr(data, typename)


def from_json(typename: str, value: Any) -> Any:
    """The ``typename`` message ``value`` (its JSON form) stands for; ``MessageError`` saying
    which field is wrong and what it must be."""
    store = typestore()
    if typename not in store.fielddefs:
        raise MessageError(f"no ROS type {typename!r} in the typestore")
    message = _message(store, typename, value, typename)
    check = _CHECKS.get(typename)
    if check is not None:
        check(message)
    return message


def _check_joint_state(message: Any) -> None:
    """``position``, ``velocity`` and ``effort`` each have a value per name, or none."""
    names = len(message.name)
    for field in ("position", "velocity", "effort"):
        count = len(getattr(message, field))
        if count not in (0, names):
            raise MessageError(
                f"{JOINT_STATE}.{field}: expected one value per joint name ({names}) or none, "
                f"got {count} values"
            )


_CHECKS: dict[str, Callable[[Any], None]] = {JOINT_STATE: _check_joint_state}
"""What a type asks of its fields beyond their types."""


def stamp_ns(message: Any) -> int | None:
    """The message's time (ns, clipped to >= 0): its ``header``'s stamp, or, for a list of
    stamped messages (``TFMessage``, ``MarkerArray``), its first element's; ``None`` if none."""
    header = getattr(message, "header", None)
    if header is None:
        for field in getattr(message, "__dataclass_fields__", {}):
            items = getattr(message, field)
            if isinstance(items, list) and items and hasattr(items[0], "header"):
                header = items[0].header
                break
    if header is None:
        return None
    return max(0, header.stamp.sec * NANOSECONDS + header.stamp.nanosec)


# -- JSON -> message -----------------------------------------------------------------------


def _fail(where: str, expected: str, value: Any) -> MessageError:
    if isinstance(value, list):
        shown = f"an array of {len(value)} values"
    elif isinstance(value, dict):
        shown = "an object"
    else:
        shown = repr(value)
    if len(shown) > 60:
        shown = shown[:57] + "..."
    return MessageError(f"{where}: expected {expected}, got {shown}")


def _message(store: Any, typename: str, value: Any, where: str) -> Any:
    if not isinstance(value, dict):
        raise _fail(where, f"a {typename} (a JSON object)", value)
    _consts, fields = store.fielddefs[typename]
    args: dict[str, Any] = {}
    for name, desc in fields:
        if name == "structure_needs_at_least_one_member":  # an empty message's placeholder
            args[name] = 0
            continue
        path = f"{where}.{name}"
        if name not in value:
            raise MessageError(f"{path} is missing: expected {_describe(desc)}")
        args[name] = _field(store, desc, value[name], path)
    if typename in _STAMPS and not 0 <= args["nanosec"] < NANOSECONDS:
        raise _fail(f"{where}.nanosec", f"an int in [0, {NANOSECONDS})", args["nanosec"])
    return store.types[typename](**args)


def _describe(desc: tuple[int, Any]) -> str:
    kind, spec = desc
    if kind == _BASE:
        return str(spec[0])
    if kind == _NAME:
        return f"a {spec}"
    (item_kind, item), count = spec
    item_name = item[0] if item_kind == _BASE else item
    size = "" if count == 0 else (str(count) if kind == _ARRAY else f"<={count}")
    return f"{item_name}[{size}] (a JSON array)"


def _field(store: Any, desc: tuple[int, Any], value: Any, where: str) -> Any:
    kind, spec = desc
    if kind == _BASE:
        return _scalar(spec[0], spec[1], value, where)
    if kind == _NAME:
        return _message(store, spec, value, where)
    (item_kind, item), count = spec
    if not isinstance(value, list):
        raise _fail(where, _describe(desc), value)
    if kind == _ARRAY and len(value) != count:
        raise _fail(where, f"{_describe(desc)} of exactly {count} values", value)
    if kind == _SEQUENCE and count and len(value) > count:
        raise _fail(where, f"{_describe(desc)} of at most {count} values", value)
    if item_kind == _NAME:
        return [_message(store, item, v, f"{where}[{i}]") for i, v in enumerate(value)]
    typ, bound = item
    items = [_scalar(typ, bound, v, f"{where}[{i}]") for i, v in enumerate(value)]
    if typ in ("string", "bounded_string"):
        return items
    return np.array(items, dtype=_DTYPES[typ])


def _scalar(typ: str, bound: int, value: Any, where: str) -> Any:
    if typ in ("string", "bounded_string"):
        if not isinstance(value, str):
            raise _fail(where, "string", value)
        try:
            size = len(value.encode("utf-8"))
        except UnicodeEncodeError:
            raise _fail(where, "a string of Unicode characters (UTF-8)", value) from None
        if bound and size > bound:
            raise _fail(where, f"a string of at most {bound} bytes", value)
        return value
    if typ == "bool":
        if not isinstance(value, bool):
            raise _fail(where, "bool (true or false)", value)
        return value
    if typ in _INT_RANGES:
        low, high = _INT_RANGES[typ]
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value < high:
            raise _fail(where, f"{typ} (an integer in [{low}, {high - 1}])", value)
        return value
    if typ in ("float32", "float64"):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _fail(where, f"{typ} (a number)", value)
        number = float(value)
        if not math.isfinite(number) or (typ == "float32" and abs(number) > _FLOAT32_MAX):
            raise _fail(where, f"a finite {typ}", value)
        return number
    raise MessageError(f"{where}: the ROS type {typ!r} cannot be written from JSON")


# -- the Kinect's cloud ----------------------------------------------------------------------


class _Cloud(msgspec.Struct, frozen=True):
    t: float
    points: list[tuple[float, float, float]]
    colors: list[tuple[int, int, int]]
    frame_id: str = "world"


_CLOUD_ROW = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4")])
_FLOAT32 = 7
"""``sensor_msgs/msg/PointField.FLOAT32``."""
_CLOUD_SHAPE = '{"t": seconds, "points": [[x, y, z], ...], "colors": [[r, g, b], ...]}'


def point_cloud2(payload: bytes) -> RosMessage:
    """The Kinect topic's ``{"t", "points", "colors"}`` as an unordered ``PointCloud2``: x, y, z
    float32 and ``rgb`` packed the PCL way (0x00RRGGBB in a float32 field)."""
    try:
        cloud = msgspec.json.decode(payload, type=_Cloud)
    except (msgspec.ValidationError, msgspec.DecodeError) as error:
        raise MessageError(
            f"not a point cloud message ({error}); expected {_CLOUD_SHAPE}"
        ) from None
    if len(cloud.points) != len(cloud.colors):
        raise MessageError(
            f"a point cloud needs one colour per point: {len(cloud.points)} points, "
            f"{len(cloud.colors)} colours"
        )
    if not 0 <= cloud.t < 2**31:  # builtin_interfaces/Time's sec is an int32
        raise MessageError(
            f"the point cloud's time must be 0 to 2**31 s (a ROS time), got {cloud.t!r}"
        )
    points = np.array(cloud.points, dtype=np.float64).reshape(-1, 3)
    colors = np.array(cloud.colors, dtype=np.int64).reshape(-1, 3)
    if not np.all(np.isfinite(points)) or np.any(np.abs(points) > _FLOAT32_MAX):
        raise MessageError("the point cloud's points must be finite float32 values (m)")
    if np.any((colors < 0) | (colors > 255)):
        raise MessageError("the point cloud's colours must be [r, g, b] with values in [0, 255]")
    rows = np.zeros(len(points), dtype=_CLOUD_ROW)
    for axis, column in enumerate("xyz"):
        rows[column] = points[:, axis]
    rows["rgb"] = (colors[:, 0] << 16) | (colors[:, 1] << 8) | colors[:, 2]
    stamp = Time.from_seconds(max(0.0, cloud.t))
    store = typestore()
    types = store.types
    message = types[POINT_CLOUD2](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=stamp.sec, nanosec=stamp.nanosec),
            frame_id=cloud.frame_id,
        ),
        height=1,
        width=len(rows),
        fields=[
            types["sensor_msgs/msg/PointField"](name=name, offset=4 * k, datatype=_FLOAT32, count=1)
            for k, name in enumerate(("x", "y", "z", "rgb"))
        ],
        is_bigendian=False,
        point_step=_CLOUD_ROW.itemsize,
        row_step=_CLOUD_ROW.itemsize * len(rows),
        data=np.frombuffer(rows.tobytes(), dtype=np.uint8),
        is_dense=True,
    )
    return serialize(message, POINT_CLOUD2)


POINT_STAMPED_TYPE = json_type(POINT_STAMPED)
POINT_CLOUD2_TYPE = RosType(POINT_CLOUD2, point_cloud2)
JOINT_STATE_TYPE = json_type(JOINT_STATE)
TF_MESSAGE_TYPE = json_type(TF_MESSAGE)
MARKER_ARRAY_TYPE = json_type(MARKER_ARRAY)
DECISION_TYPE = json_type(DECISION)
TASK_TREE_TYPE = json_type(TASK_TREE)
ELLIPSE_TYPE = json_type(ELLIPSE)
