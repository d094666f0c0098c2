"""An Intel RealSense depth camera (D400 series) as a ``CameraSource``, through ``pyrealsense2``.

The SDK's pipeline streams depth (z16) and colour (rgb8) at 640x480 and 30 fps; each frame
set whose depth and colour were taken together (timestamps within half a frame) becomes one
cloud: the depth back-projected with the depth stream's intrinsics and coloured from the
colour image through the SDK's depth→colour extrinsics (``cobench.perception.rgbd``), in the
world frame by the camera's calibration. A cloud's time is the SDK's frame timestamp (the
host's clock on a D400 with global time, the default).

``recording=`` plays a file the SDK recorded (``rs.recorder``, the RealSense Viewer's record
button: ``.bag``, ``.db3`` for the newer SDKs) through the same pipeline, frame by frame (not
in real time: nothing is dropped), ending with the file.

Needs the ``realsense`` extra: ``pip install 'cobench[realsense]'`` (``pyrealsense2``).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.perception.camera_source import import_extra
from cobench.perception.cloud import PointCloud, check_transform
from cobench.perception.rgbd import rgbd_to_cloud
from cobench.scene.camera import CameraIntrinsics

SIZE = (640, 480)
FPS = 30
FRAME_TIMEOUT = 10.0
"""Seconds without a frame after which a live camera is taken to have stopped."""

_POLL_MS = 100


def import_pyrealsense2() -> Any:
    """The SDK; ``MissingExtraError`` naming the ``realsense`` extra when it is missing."""
    return import_extra("pyrealsense2", "realsense", "the RealSense camera (--camera realsense)")


def intrinsics_of(profile: Any) -> CameraIntrinsics:
    """A video stream profile's ``rs.intrinsics`` as ``CameraIntrinsics``."""
    k = profile.get_intrinsics()
    return CameraIntrinsics(int(k.width), int(k.height), k.fx, k.fy, k.ppx, k.ppy)


def extrinsics_matrix(extrinsics: Any) -> NDArray[np.float64]:
    """An ``rs.extrinsics`` (its rotation column-major) as a 4x4 transform."""
    transform = np.eye(4)
    transform[:3, :3] = np.asarray(extrinsics.rotation, dtype=np.float64).reshape(3, 3).T
    transform[:3, 3] = extrinsics.translation
    return transform


class RealSenseSource:
    """A RealSense camera, or a recording of one, as world-frame clouds.

    Args:
        camera_to_world: the depth camera's pose in the world (4x4, OpenCV axes as the SDK
            has them: x right, y down, z forward), e.g. ``CameraPose.table_from_camera``.
        recording: a file the SDK recorded, played instead of the live camera.
        serial: which camera, when several are plugged in (None: any).
        timeout: seconds to wait for a frame before ``TimeoutError``.
        frame: the clouds' camera name.
    """

    def __init__(
        self,
        camera_to_world: ArrayLike | None,
        *,
        recording: Path | None = None,
        serial: str | None = None,
        timeout: float = FRAME_TIMEOUT,
        frame: str = "realsense",
    ) -> None:
        rs = import_pyrealsense2()
        self._rs = rs
        self.camera_to_world = check_transform(camera_to_world)
        self.recording = recording
        self.timeout = timeout
        self.frame = frame
        config = rs.config()
        if recording is not None:
            if not recording.is_file():
                raise FileNotFoundError(f"no RealSense recording at {recording}")
            config.enable_device_from_file(str(recording), repeat_playback=False)
        else:
            if serial is not None:
                config.enable_device(serial)
            config.enable_stream(rs.stream.depth, *SIZE, rs.format.z16, FPS)
            config.enable_stream(rs.stream.color, *SIZE, rs.format.rgb8, FPS)
        self._pipeline = rs.pipeline()
        self._playback = None
        try:
            if recording is not None:
                # Frame by frame from the first: set on the device the pipeline will start
                # (set after the start, the first frame sets may already be gone).
                self._playback = config.resolve(self._pipeline).get_device().as_playback()
                self._playback.set_real_time(False)
            profile = self._pipeline.start(config)
        except RuntimeError as error:
            what = f"play {recording}" if recording else "start a RealSense camera"
            hint = "" if recording else " (is one plugged in, on a USB 3 port?)"
            raise RuntimeError(f"could not {what}: {error}{hint}") from None
        try:
            self._configure(profile)
        except Exception:
            self._pipeline.stop()
            raise
        self._last_frame = -1
        self._depth: Any = None
        self._colour: Any = None
        self._closed = False

    def _configure(self, profile: Any) -> None:
        rs = self._rs
        depth = profile.get_stream(rs.stream.depth).as_video_stream_profile()
        colour = profile.get_stream(rs.stream.color).as_video_stream_profile()
        if colour.format() not in (rs.format.rgb8, rs.format.bgr8):
            raise ValueError(f"the colour stream is {colour.format()}: rgb8 or bgr8 is needed")
        self._bgr = colour.format() == rs.format.bgr8
        self.depth_intrinsics = intrinsics_of(depth)
        self.colour_intrinsics = intrinsics_of(colour)
        self.depth_to_colour = extrinsics_matrix(depth.get_extrinsics_to(colour))
        self.depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        self._half_frame_ms = 500.0 / max(1, int(depth.fps()))

    def __call__(self) -> PointCloud | None:
        """The next cloud; None at the end of a recording; ``TimeoutError`` if a live camera
        sends no frame for ``timeout`` seconds."""
        deadline = time.monotonic() + self.timeout
        while not self._closed:
            ok, frames = self._pipeline.try_wait_for_frames(_POLL_MS)
            if ok:
                cloud = self._cloud(frames)
                if cloud is not None:
                    return cloud
                continue
            if self._playback is not None and self._ended():
                return None
            if time.monotonic() > deadline:
                raise TimeoutError(f"no frame from the RealSense camera in {self.timeout} s")
        return None

    def _ended(self) -> bool:
        assert self._playback is not None
        return bool(self._playback.current_status() == self._rs.playback_status.stopped)

    def _cloud(self, frames: Any) -> PointCloud | None:
        """The cloud of the newest depth and colour frames, each the newest of its stream in
        this or an earlier frame set: None while they were taken apart, or when the depth
        frame is the last one's (a recording's frame sets repeat frames). The SDK's syncer
        may hand a stream's frame over in a set of its own, or beside the other stream's
        previous frame, on a loaded machine: pairing across sets keeps every frame."""
        depth, colour = frames.get_depth_frame(), frames.get_color_frame()
        if depth:
            depth.keep()  # beyond this frame set's life: the SDK reuses its frames otherwise
            self._depth = depth
        if colour:
            colour.keep()
            self._colour = colour
        depth, colour = self._depth, self._colour
        if depth is None or colour is None:
            return None
        if abs(depth.get_timestamp() - colour.get_timestamp()) > self._half_frame_ms:
            return None
        number = int(depth.get_frame_number())
        if number == self._last_frame:
            return None
        self._last_frame = number
        rgb = np.asanyarray(colour.get_data())
        return rgbd_to_cloud(
            np.asanyarray(depth.get_data()),
            self.depth_intrinsics,
            self.camera_to_world,
            rgb[..., ::-1] if self._bgr else rgb,
            t=float(depth.get_timestamp()) / 1000.0,
            frame=self.frame,
            depth_scale=self.depth_scale,
            colour_intrinsics=self.colour_intrinsics,
            depth_to_colour=self.depth_to_colour,
        )

    def close(self) -> None:
        """Stop the pipeline (once)."""
        if not self._closed:
            self._closed = True
            self._depth = self._colour = None  # frames kept go back to the SDK first
            self._pipeline.stop()
