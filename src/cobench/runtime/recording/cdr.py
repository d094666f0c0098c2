"""ROS 2 messages in CDR for the recorder: the standard types a cobench topic fits.

A bus payload is JSON (``cobench.runtime.codec``); where a topic has the shape of a standard
ROS 2 type, the recorder writes it as that type in CDR (little-endian, XCDR1, what ROS 2's
middlewares and ``ros2 bag`` use), with the type's full message definition as the MCAP schema
(``ros2msg``), so Foxglove, ``ros2 bag`` and ``rosbags`` decode it without cobench:

- ``geometry_msgs/msg/PointStamped``: the hand (``/hand/position``, ``/hand/command``); a
  ``HandPosition``'s extra fields (``confidence``, ``stale``) have no place in it;
- ``sensor_msgs/msg/PointCloud2``: the virtual Kinect's downsampled cloud (``/kinect/points``,
  ``{"t", "points", "colors"}`` in the world frame) as x, y, z float32 and a packed ``rgb``.

Each conversion checks its payload and raises ``MessageError`` when it does not fit the type.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import msgspec

from cobench.runtime.codec import MessageError
from cobench.runtime.nodes.messages import NANOSECONDS, PointStampedPayload, Time

POINT_STAMPED = "geometry_msgs/msg/PointStamped"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"

_SEPARATOR = "=" * 80 + "\n"

_HEADER_DEFS = (
    "MSG: std_msgs/Header\n"
    "# Standard metadata for higher-level stamped data types.\n"
    "# This is generally used to communicate timestamped data\n"
    "# in a particular coordinate frame.\n"
    "\n"
    "# Two-integer timestamp that is expressed as seconds and nanoseconds.\n"
    "builtin_interfaces/Time stamp\n"
    "\n"
    "# Transform frame with which this data is associated.\n"
    "string frame_id\n" + _SEPARATOR + "MSG: builtin_interfaces/Time\n"
    "# This message communicates ROS Time defined here:\n"
    "# https://design.ros2.org/articles/clock_and_time.html\n"
    "\n"
    "# The seconds component, valid over all int32 values.\n"
    "int32 sec\n"
    "\n"
    "# The nanoseconds component, valid in the range [0, 10e9).\n"
    "uint32 nanosec\n"
)

POINT_STAMPED_MSGDEF = (
    "# This represents a Point with reference coordinate frame and timestamp\n"
    "\n"
    "std_msgs/Header header\n"
    "Point point\n" + _SEPARATOR + _HEADER_DEFS + _SEPARATOR + "MSG: geometry_msgs/Point\n"
    "# This contains the position of a point in free space\n"
    "float64 x\n"
    "float64 y\n"
    "float64 z\n"
)
"""``geometry_msgs/msg/PointStamped`` with its dependencies, as ``ros2 bag record`` writes it."""

POINT_CLOUD2_MSGDEF = (
    "# This message holds a collection of N-dimensional points, which may\n"
    "# contain additional information such as normals, intensity, etc.\n"
    "\n"
    "std_msgs/Header header\n"
    "\n"
    "# 2D structure of the point cloud. If the cloud is unordered, height is\n"
    "# 1 and width is the length of the point cloud.\n"
    "uint32 height\n"
    "uint32 width\n"
    "\n"
    "# Describes the channels and their layout in the binary data blob.\n"
    "PointField[] fields\n"
    "\n"
    "bool    is_bigendian # Is this data bigendian?\n"
    "uint32  point_step   # Length of a point in bytes\n"
    "uint32  row_step     # Length of a row in bytes\n"
    "uint8[] data         # Actual point data, size is (row_step*height)\n"
    "\n"
    "bool is_dense        # True if there are no invalid points\n"
    + _SEPARATOR
    + _HEADER_DEFS
    + _SEPARATOR
    + "MSG: sensor_msgs/PointField\n"
    "# This message holds the description of one point entry in the\n"
    "# PointCloud2 message format.\n"
    "uint8 INT8    = 1\n"
    "uint8 UINT8   = 2\n"
    "uint8 INT16   = 3\n"
    "uint8 UINT16  = 4\n"
    "uint8 INT32   = 5\n"
    "uint8 UINT32  = 6\n"
    "uint8 FLOAT32 = 7\n"
    "uint8 FLOAT64 = 8\n"
    "\n"
    "# Common PointField names are x, y, z, intensity, rgb, rgba\n"
    "string name      # Name of field\n"
    "uint32 offset    # Offset from start of point struct\n"
    "uint8  datatype  # Datatype enumeration, see above\n"
    "uint32 count     # How many elements in the field\n"
)
"""``sensor_msgs/msg/PointCloud2`` with its dependencies."""


class CdrWriter:
    """Little-endian plain CDR (XCDR1), the ROS 2 serialization: primitives aligned to their
    size, counted from the end of the 4-byte encapsulation header."""

    def __init__(self) -> None:
        self._buffer = bytearray(b"\x00\x01\x00\x00")  # CDR_LE, no options

    def _align(self, size: int) -> None:
        padding = -(len(self._buffer) - 4) % size
        self._buffer.extend(b"\x00" * padding)

    def _pack(self, code: str, size: int, value: Any) -> CdrWriter:
        self._align(size)
        self._buffer.extend(struct.pack("<" + code, value))
        return self

    def int32(self, value: int) -> CdrWriter:
        return self._pack("i", 4, value)

    def uint32(self, value: int) -> CdrWriter:
        return self._pack("I", 4, value)

    def uint8(self, value: int) -> CdrWriter:
        self._buffer.append(value)
        return self

    def boolean(self, value: bool) -> CdrWriter:
        self._buffer.append(1 if value else 0)
        return self

    def float64(self, value: float) -> CdrWriter:
        return self._pack("d", 8, value)

    def string(self, value: str) -> CdrWriter:
        data = value.encode("utf-8")
        self.uint32(len(data) + 1)
        self._buffer.extend(data)
        self._buffer.append(0)
        return self

    def octets(self, data: bytes) -> CdrWriter:
        """A ``uint8[]``: its length, then the bytes."""
        self.uint32(len(data))
        self._buffer.extend(data)
        return self

    def header(self, sec: int, nanosec: int, frame_id: str) -> CdrWriter:
        """``std_msgs/Header``."""
        return self.int32(sec).uint32(nanosec).string(frame_id)

    def getvalue(self) -> bytes:
        return bytes(self._buffer)


@dataclass(frozen=True, slots=True)
class RosMessage:
    """One bus payload as a ROS 2 message: its CDR bytes and its stamp (ns, >= 0)."""

    data: bytes
    stamp_ns: int


@dataclass(frozen=True, slots=True)
class RosType:
    """A standard ROS 2 type a topic is recorded as: its name, definition and conversion."""

    name: str
    msgdef: str
    convert: Callable[[bytes], RosMessage]


class _Cloud(msgspec.Struct, frozen=True):
    t: float
    points: list[tuple[float, float, float]]
    colors: list[tuple[int, int, int]]
    frame_id: str = "world"


def _decode(payload: bytes, type_: type[Any], what: str) -> Any:
    try:
        return msgspec.json.decode(payload, type=type_)
    except (msgspec.ValidationError, msgspec.DecodeError) as error:
        raise MessageError(f"not a {what}: {error}") from None


def _stamp_ns(sec: int, nanosec: int) -> int:
    if not (-(2**31) <= sec < 2**31 and 0 <= nanosec < NANOSECONDS):
        raise MessageError(f"stamp out of range: sec {sec}, nanosec {nanosec}")
    return max(0, sec * NANOSECONDS + nanosec)


def point_stamped(payload: bytes) -> RosMessage:
    """A ``PointStamped``-shaped JSON payload (``HandPosition`` too) in CDR."""
    message = _decode(payload, PointStampedPayload, POINT_STAMPED)
    point, stamp = message.point, message.header.stamp
    for axis in (point.x, point.y, point.z):
        if not math.isfinite(axis):
            raise MessageError(f"not a {POINT_STAMPED}: the point must be finite")
    stamp_ns = _stamp_ns(stamp.sec, stamp.nanosec)
    cdr = CdrWriter().header(stamp.sec, stamp.nanosec, message.header.frame_id)
    cdr.float64(point.x).float64(point.y).float64(point.z)
    return RosMessage(cdr.getvalue(), stamp_ns)


_FLOAT32, _POINT_STEP = 7, 16


def point_cloud2(payload: bytes) -> RosMessage:
    """The Kinect topic's ``{"t", "points", "colors"}`` as an unordered ``PointCloud2``: x, y, z
    float32 and ``rgb`` packed the PCL way (0x00RRGGBB in a float32 field)."""
    cloud = _decode(payload, _Cloud, "point cloud message {t, points, colors}")
    if len(cloud.points) != len(cloud.colors):
        raise MessageError(
            f"a point cloud needs one colour per point: {len(cloud.points)} points, "
            f"{len(cloud.colors)} colours"
        )
    if not math.isfinite(cloud.t):
        raise MessageError(f"the point cloud's time must be finite, got {cloud.t!r}")
    stamp = Time.from_seconds(max(0.0, cloud.t))
    data = bytearray()
    try:
        for (x, y, z), (r, g, b) in zip(cloud.points, cloud.colors, strict=True):
            packed = ((r & 0xFF) << 16) | ((g & 0xFF) << 8) | (b & 0xFF)
            data.extend(struct.pack("<fffI", x, y, z, packed))
    except (OverflowError, struct.error) as error:
        raise MessageError(f"a point does not fit a float32: {error}") from None
    n = len(cloud.points)
    cdr = CdrWriter().header(stamp.sec, stamp.nanosec, cloud.frame_id)
    cdr.uint32(1).uint32(n).uint32(4)
    for offset, name in enumerate(("x", "y", "z", "rgb")):
        cdr.string(name).uint32(4 * offset).uint8(_FLOAT32).uint32(1)
    cdr.boolean(False).uint32(_POINT_STEP).uint32(_POINT_STEP * n)
    cdr.octets(bytes(data)).boolean(True)
    return RosMessage(cdr.getvalue(), _stamp_ns(stamp.sec, stamp.nanosec))


POINT_STAMPED_TYPE = RosType(POINT_STAMPED, POINT_STAMPED_MSGDEF, point_stamped)
POINT_CLOUD2_TYPE = RosType(POINT_CLOUD2, POINT_CLOUD2_MSGDEF, point_cloud2)
