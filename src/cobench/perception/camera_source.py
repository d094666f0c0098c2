"""Where the tracker's clouds come from: one ``CameraSource`` protocol for every camera, live
or recorded, and the ``--camera`` forms of ``cobench node hand-tracker`` that name one.

A source is called for each frame and returns the next world-frame ``PointCloud`` (None once
a recording has ended; a live camera that stops sending raises ``TimeoutError``), and is
closed once. ``McapCloudSource`` is one; so are the live cameras:

- ``realsense``: an Intel RealSense through ``pyrealsense2`` (the ``realsense`` extra);
  ``realsense:FILE`` plays a recording of one through the same SDK pipeline;
- ``kinect``: the original Kinect through libfreenect (Debian's ``libfreenect0.5``);
  ``kinect:DIR`` plays a fakenect dump through libfreenect's own playback library;
- ``ros:ws://HOST:PORT/TOPIC``: a ``sensor_msgs/PointCloud2`` topic of a running ROS 2 system,
  through its rosbridge server (``roslibpy``, the ``ros`` extra);
- ``mcap:FILE``: ``PointCloud2`` messages recorded in an MCAP file;
- ``sim``: the simulated Kinect (``cobench.runtime.nodes.kinds.hand_tracker`` drives it).

A camera's SDK is imported only when that camera is chosen; a missing one raises
``MissingExtraError`` naming what to install. The live cameras' points are moved into the
world (table) frame by the camera's calibration, a ``CameraPose`` file written by ``cobench
calibrate camera``; RealSense and Kinect frames need one, ROS and MCAP clouds may already be
in the world frame.
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol
from urllib.parse import urlsplit

import numpy as np
from numpy.typing import NDArray

from cobench.perception.cloud import PointCloud
from cobench.scene.camera import CameraIntrinsics


class CameraSource(Protocol):
    """A stream of world-frame clouds: each call the next one (blocking until it comes),
    None once the stream has ended; ``close`` releases the camera."""

    def __call__(self) -> PointCloud | None: ...

    def close(self) -> None: ...


class MissingExtraError(ImportError):
    """A camera's SDK is not installed; the message says what to install."""


def import_extra(module: str, extra: str, camera: str) -> Any:
    """``module``, imported on first use; ``MissingExtraError`` naming the ``extra`` to
    install when it is missing."""
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise MissingExtraError(
            f"{camera} needs the {extra} extra: pip install 'cobench[{extra}]' ({error})"
        ) from error


Kind = Literal["realsense", "kinect", "ros", "mcap", "sim"]

FORMS = "realsense[:RECORDING], kinect[:DUMP], ros:ws://HOST:PORT/TOPIC, mcap:FILE or sim"
"""The ``--camera`` forms, as error messages list them."""

DEFAULT_ROSBRIDGE_PORT = 9090

_ROS_NAME = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")


@dataclass(frozen=True, slots=True)
class CameraSpec:
    """A camera named by a ``--camera`` value.

    Attributes:
        kind: which camera.
        path: ``realsense``, ``kinect``: a recording to play instead of the live camera (a
            RealSense SDK recording, a fakenect dump directory); ``mcap``: the file.
        url: ``ros``: the rosbridge server (``ws://HOST:PORT``).
        topic: ``ros``: the ``PointCloud2`` topic.
    """

    kind: Kind
    path: Path | None = None
    url: str | None = None
    topic: str | None = None

    @property
    def recording(self) -> bool:
        """A file played back (it ends; it can be played again)."""
        return self.path is not None

    @property
    def needs_calibration(self) -> bool:
        """Its points are in the camera's frame: a camera pose file must place them."""
        return self.kind in ("realsense", "kinect")

    def describe(self) -> str:
        """What it is, for messages: ``the RealSense camera``, ``the Kinect DIR``, ..."""
        if self.kind == "ros":
            return f"{self.topic} from {self.url}"
        if self.kind == "mcap":
            return str(self.path)
        name = _NAMES[self.kind]
        return name if self.path is None else f"{name} {self.path}"


_NAMES = {
    "realsense": "the RealSense camera",
    "kinect": "the Kinect",
    "sim": "the simulated Kinect",
}


def parse_camera(text: str) -> CameraSpec:
    """The camera a ``--camera`` value names (see the module doc); ``ValueError`` saying
    which forms are expected."""
    kind, _, rest = text.strip().partition(":")
    if kind == "sim" and not rest:
        return CameraSpec("sim")
    recording = Path(rest) if rest else None
    if kind == "realsense":
        return CameraSpec("realsense", path=recording)
    if kind == "kinect":
        return CameraSpec("kinect", path=recording)
    if kind == "mcap" and rest:
        return CameraSpec("mcap", path=Path(rest))
    if kind == "ros" and rest:
        url, topic = parse_ros_url(rest)
        return CameraSpec("ros", url=url, topic=topic)
    raise ValueError(f"expected {FORMS}, got {text!r}")


def parse_ros_url(text: str) -> tuple[str, str]:
    """``ws://HOST[:PORT]/TOPIC`` as the rosbridge server's URL (port 9090 when not given) and
    the topic (the path, e.g. ``/camera/depth/color/points``); ``ValueError`` if it is not."""
    expected = f"expected ros:ws://HOST:PORT/TOPIC (e.g. ws://127.0.0.1:9090/points), got {text!r}"
    try:
        parts = urlsplit(text)
        port = parts.port or DEFAULT_ROSBRIDGE_PORT
    except ValueError:
        raise ValueError(expected) from None
    if parts.scheme not in ("ws", "wss") or not parts.hostname or parts.query or parts.fragment:
        raise ValueError(expected)
    topic = parts.path.rstrip("/")
    if not _ROS_NAME.match(topic):
        raise ValueError(f"{expected}: {topic or 'no topic'!r} is not a ROS topic name")
    host = f"[{parts.hostname}]" if ":" in parts.hostname else parts.hostname
    return f"{parts.scheme}://{host}:{port}", topic


def camera_transform(spec: CameraSpec, calibration: Path | None) -> NDArray[np.float64] | None:
    """The camera→world transform of ``spec`` from its calibration file (a ``CameraPose``
    YAML file); None for a ROS or MCAP cloud without one (taken as already in the world
    frame). ``ValueError`` naming the file if it does not parse, or when a RealSense or
    Kinect camera has none."""
    from cobench.perception.calibration import CameraPose

    if spec.kind == "sim":
        if calibration is not None:
            raise ValueError(
                "--calibration is for real cameras: the simulated Kinect knows its own pose"
            )
        return None
    if calibration is None:
        if spec.needs_calibration:
            raise ValueError(
                f"--camera {spec.kind} needs --calibration FILE, the camera's pose on the "
                "table (cobench calibrate camera --out FILE): its points are in the camera's "
                "frame, and the tracker looks for the hand in the table's"
            )
        return None
    return np.asarray(CameraPose.from_yaml(calibration).table_from_camera, dtype=np.float64)


def check_camera(spec: CameraSpec) -> None:
    """Before opening it: ``MissingExtraError`` (naming what to install) if the camera's SDK
    is missing; ``FileNotFoundError`` or ``ValueError`` (naming the file) if its recording is
    not there or not one."""
    if spec.path is not None and spec.kind in ("realsense", "mcap") and not spec.path.is_file():
        raise FileNotFoundError(
            f"no {'MCAP file' if spec.kind == 'mcap' else 'recording'} at {spec.path}"
        )
    if spec.kind == "realsense":
        from cobench.perception.realsense import import_pyrealsense2

        import_pyrealsense2()
    elif spec.kind == "kinect":
        from cobench.perception.kinect import find_libfreenect, read_fakenect_index

        if spec.path is not None:
            read_fakenect_index(spec.path)
        find_libfreenect(playback=spec.path is not None)
    elif spec.kind == "ros":
        from cobench.perception.ros_source import import_roslibpy

        import_roslibpy()
    elif spec.kind == "mcap":
        from cobench.perception.mcap_source import INSTALL_HINT

        for module in ("mcap.reader", "mcap_ros2.decoder"):
            try:
                importlib.import_module(module)
            except ImportError as error:
                raise MissingExtraError(f"{INSTALL_HINT} ({error})") from error


def open_camera(
    spec: CameraSpec,
    camera_to_world: NDArray[np.float64] | None,
    *,
    topic: str | None = None,
    intrinsics: CameraIntrinsics | None = None,
) -> CameraSource:
    """The source of ``spec`` (not ``sim``, which the node steps itself), its points moved by
    ``camera_to_world``. ``topic``: an MCAP file's cloud topic (None: every one);
    ``intrinsics``: the Kinect's depth camera (None: its nominal ones)."""
    if spec.kind == "realsense":
        from cobench.perception.realsense import RealSenseSource

        return RealSenseSource(camera_to_world, recording=spec.path)
    if spec.kind == "kinect":
        from cobench.perception.kinect import KinectSource

        return KinectSource(camera_to_world, dump=spec.path, intrinsics=intrinsics)
    if spec.kind == "ros":
        from cobench.perception.ros_source import RosCloudSource

        return RosCloudSource(str(spec.url), str(spec.topic), camera_to_world)
    if spec.kind == "mcap":
        from cobench.perception.mcap_source import McapCloudSource

        return McapCloudSource(Path(str(spec.path)), topic, camera_to_world)
    raise ValueError(f"--camera {spec.kind} is not a camera source the node can open")
