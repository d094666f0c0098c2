"""A real camera path: ``sensor_msgs/msg/PointCloud2`` recordings in MCAP files.

Any RGB-D camera driver under ROS 2 (``realsense2_camera``, ``azure_kinect_ros_driver``,
``openni2_camera``, ...) publishes registered colour clouds as ``PointCloud2``; ``ros2 bag
record -s mcap`` stores them in an MCAP file. ``read_pointclouds`` yields them as world-frame
``PointCloud`` objects for the tracker: the ``x``, ``y``, ``z`` fields (float32 or float64)
and the colour (``rgb`` or ``rgba``, packed in a float32 or uint32 the PCL way) are decoded,
invalid (NaN) points dropped, and the points moved by the camera→world transform you give (the
camera's extrinsic calibration against the table). ``McapCloudSource`` is the same as a frame
source for ``HandTrackerNode``; ``write_pointclouds`` records clouds (e.g. the simulator's).

Reading and writing need the ``mcap`` and ``mcap-ros2-support`` packages, imported on first
use: ``pip install 'mcap>=1.2' 'mcap-ros2-support>=0.5'``. Decoding a message
(``pointcloud2_to_cloud``) needs neither.
"""

from __future__ import annotations

import base64
import importlib
import math
from collections.abc import Generator, Iterable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from cobench.perception.cloud import CloudLike, PointCloud, check_transform

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"

INSTALL_HINT = (
    "reading or writing MCAP recordings needs the mcap and mcap-ros2-support packages: "
    "pip install 'mcap>=1.2' 'mcap-ros2-support>=0.5'"
)

POINTCLOUD2_MSGDEF = """\
std_msgs/Header header
uint32 height
uint32 width
sensor_msgs/PointField[] fields
bool is_bigendian
uint32 point_step
uint32 row_step
uint8[] data
bool is_dense
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: sensor_msgs/PointField
uint8 INT8    = 1
uint8 UINT8   = 2
uint8 INT16   = 3
uint8 UINT16  = 4
uint8 INT32   = 5
uint8 UINT32  = 6
uint8 FLOAT32 = 7
uint8 FLOAT64 = 8
string name
uint32 offset
uint8  datatype
uint32 count
"""
"""The ROS 2 message definition of ``PointCloud2`` with its dependencies (the MCAP schema)."""

_DATATYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
"""``sensor_msgs/PointField`` datatype codes → numpy type codes."""

FLOAT32, UINT32 = 7, 6


def _module(name: str) -> Any:
    try:
        return importlib.import_module(name)
    except ImportError as error:
        raise ImportError(f"{INSTALL_HINT} ({error})") from error


def _get(message: Any, name: str) -> Any:
    """A field of a decoded message (an object with attributes) or of a dict."""
    if isinstance(message, dict):
        return message[name]
    return getattr(message, name)


def stamp_seconds(message: Any) -> float:
    """The message's ``header.stamp`` in seconds (ROS 2's ``sec``/``nanosec``, or ROS 1's
    ``secs``/``nsecs`` in a rosbridge message from a ROS 1 system)."""
    stamp = _get(_get(message, "header"), "stamp")
    if isinstance(stamp, dict) and "secs" in stamp:
        return float(stamp["secs"]) + float(stamp["nsecs"]) * 1e-9
    return float(_get(stamp, "sec")) + float(_get(stamp, "nanosec")) * 1e-9


def pointcloud2_to_cloud(
    message: Any,
    camera_to_world: ArrayLike | None = None,
    t: float | None = None,
    frame: str | None = None,
) -> PointCloud:
    """A decoded ``PointCloud2`` (a message object, or its JSON form as a dict, ``data`` as
    bytes, a list of ints or rosbridge's base64 text) as a world-frame ``PointCloud``
    (``camera_to_world`` None: the points are already in the world frame).

    Needs float ``x``, ``y``, ``z`` fields and a packed ``rgb``/``rgba`` field (float32 or
    uint32, 0x00RRGGBB); NaN points are dropped. ``t`` defaults to the header's stamp, the
    frame to the header's ``frame_id``. ``ValueError`` names what is missing or inconsistent.
    """
    transform = check_transform(camera_to_world)
    fields = {str(_get(f, "name")): f for f in _get(message, "fields")}
    for name in ("x", "y", "z"):
        if name not in fields:
            raise ValueError(f"the PointCloud2 has no {name!r} field (fields: {sorted(fields)})")
    colour = "rgb" if "rgb" in fields else "rgba" if "rgba" in fields else None
    if colour is None:
        raise ValueError(
            f"the PointCloud2 has no 'rgb' or 'rgba' field (fields: {sorted(fields)}); "
            "the tracker needs a registered colour cloud"
        )
    height, width = int(_get(message, "height")), int(_get(message, "width"))
    point_step, row_step = int(_get(message, "point_step")), int(_get(message, "row_step"))
    order = ">" if bool(_get(message, "is_bigendian")) else "<"
    names, formats, offsets = [], [], []
    for name in ("x", "y", "z", colour):
        f = fields[name]
        code = int(_get(f, "datatype"))
        if code not in _DATATYPES:
            raise ValueError(f"field {name!r} has an unknown datatype {code}")
        if name == colour and code not in (FLOAT32, UINT32):
            raise ValueError(f"field {name!r} must be a packed float32 or uint32, got type {code}")
        if name != colour and code not in (FLOAT32, 8):
            raise ValueError(f"field {name!r} must be float32 or float64, got type {code}")
        names.append(name)
        formats.append(order + ("u4" if name == colour else _DATATYPES[code]))
        offsets.append(int(_get(f, "offset")))
    dtype = np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step}
    )
    if point_step < dtype.itemsize or row_step < width * point_step:
        raise ValueError(
            f"inconsistent PointCloud2 layout: point_step {point_step}, "
            f"row_step {row_step}, width {width}"
        )
    data = _get(message, "data")
    if isinstance(data, str):  # rosbridge's JSON writes uint8[] as base64 text
        data = base64.b64decode(data, validate=True)
    raw = np.frombuffer(
        bytes(data) if not isinstance(data, bytes | bytearray) else data, dtype=np.uint8
    )
    if raw.size < height * row_step:
        raise ValueError(
            f"PointCloud2 data has {raw.size} bytes, expected {height} rows of {row_step}"
        )
    rows = raw[: height * row_step].reshape(height, row_step)[:, : width * point_step]
    points = np.ascontiguousarray(rows).reshape(-1).view(dtype)
    xyz = np.column_stack([points["x"], points["y"], points["z"]]).astype(np.float64)
    valid = np.all(np.isfinite(xyz), axis=1)
    packed = points[colour][valid].astype(np.uint32)
    rgb = np.column_stack([(packed >> 16) & 0xFF, (packed >> 8) & 0xFF, packed & 0xFF])
    world = xyz[valid] @ transform[:3, :3].T + transform[:3, 3]
    when = stamp_seconds(message) if t is None else float(t)
    if not math.isfinite(when):
        raise ValueError(f"cloud time must be finite, got {when!r}")
    name = frame if frame is not None else str(_get(_get(message, "header"), "frame_id"))
    return PointCloud(world.astype(np.float32), rgb.astype(np.uint8), when, frame=name)


def cloud_to_pointcloud2(
    cloud: CloudLike, world_to_camera: ArrayLike | None = None, frame_id: str = "camera"
) -> dict[str, Any]:
    """A cloud as a ``PointCloud2`` message (a dict the MCAP writer encodes): one row of
    x, y, z float32 and a packed float32 ``rgb``, the points moved by ``world_to_camera``."""
    transform = check_transform(world_to_camera, "world_to_camera")
    xyz = np.asarray(cloud.xyz, dtype=np.float64) @ transform[:3, :3].T + transform[:3, 3]
    rgb = np.asarray(cloud.rgb, dtype=np.uint32)
    packed = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
    record = np.zeros(
        xyz.shape[0], dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4")]
    )
    record["x"], record["y"], record["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    record["rgb"] = packed
    sec = math.floor(cloud.t)
    nanosec = min(999_999_999, round((cloud.t - sec) * 1e9))

    def field(name: str, offset: int) -> dict[str, Any]:
        return {"name": name, "offset": offset, "datatype": FLOAT32, "count": 1}

    return {
        "header": {"stamp": {"sec": int(sec), "nanosec": int(nanosec)}, "frame_id": frame_id},
        "height": 1,
        "width": int(xyz.shape[0]),
        "fields": [field("x", 0), field("y", 4), field("z", 8), field("rgb", 12)],
        "is_bigendian": False,
        "point_step": 16,
        "row_step": 16 * int(xyz.shape[0]),
        "data": record.tobytes(),
        "is_dense": True,
    }


def write_pointclouds(
    path: str | Path,
    clouds: Iterable[CloudLike],
    topic: str = "/camera/depth/color/points",
    world_to_camera: ArrayLike | None = None,
    frame_id: str = "camera",
) -> int:
    """Record ``clouds`` as ``PointCloud2`` messages on ``topic`` in a new MCAP file; returns
    how many were written. Log times are the clouds' times."""
    writer_module = _module("mcap_ros2.writer")
    count = 0
    with open(path, "wb") as stream:
        writer = writer_module.Writer(stream)
        schema = writer.register_msgdef(POINTCLOUD2, POINTCLOUD2_MSGDEF)
        for cloud in clouds:
            stamp = max(0, round(cloud.t * 1e9))
            message = cloud_to_pointcloud2(cloud, world_to_camera, frame_id)
            writer.write_message(
                topic, schema, message, log_time=stamp, publish_time=stamp, sequence=count
            )
            count += 1
        writer.finish()
    return count


def read_pointclouds(
    path: str | Path,
    topic: str | None = None,
    camera_to_world: ArrayLike | None = None,
    frame: str | None = None,
) -> Generator[PointCloud, None, None]:
    """The ``PointCloud2`` messages of an MCAP file (on ``topic``, or on every topic) as
    world-frame clouds, in log-time order. Times are the header stamps."""
    transform = check_transform(camera_to_world)
    reader_module = _module("mcap.reader")
    decoder_module = _module("mcap_ros2.decoder")
    with open(path, "rb") as stream:
        reader = reader_module.make_reader(
            stream, decoder_factories=[decoder_module.DecoderFactory()]
        )
        topics = None if topic is None else [topic]
        for schema, _channel, _message, decoded in reader.iter_decoded_messages(
            topics=topics, log_time_order=True
        ):
            if schema is None or schema.name not in (POINTCLOUD2, "sensor_msgs/PointCloud2"):
                continue
            yield pointcloud2_to_cloud(decoded, transform, frame=frame)


class McapCloudSource:
    """A recording as a frame source for ``HandTrackerNode``: each call returns the next
    cloud, then None at the end."""

    def __init__(
        self,
        path: str | Path,
        topic: str | None = None,
        camera_to_world: ArrayLike | None = None,
    ) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"no MCAP file at {self.path}")
        self._clouds = read_pointclouds(self.path, topic, camera_to_world)

    def __call__(self) -> PointCloud | None:
        return next(self._clouds, None)

    def close(self) -> None:
        """Close the file (also done when the recording ends)."""
        self._clouds.close()
