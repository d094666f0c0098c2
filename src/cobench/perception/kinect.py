"""The original Kinect (Xbox 360, v1) as a ``CameraSource``, through libfreenect (ctypes).

libfreenect has no binding on PyPI; its C library comes from the system (Debian and Ubuntu:
``apt-get install libfreenect0.5``), and this module binds the few calls it needs with
ctypes: open the device, stream 640x480 depth and RGB, and pump libusb's events in the
caller's thread (``freenect_process_events``), so each call of the source returns once a
depth frame and an RGB frame taken together (device timestamps within half a frame; its
clock runs at 60 MHz) have arrived. The live camera streams depth registered to the RGB
camera, in millimetres (``FREENECT_DEPTH_REGISTERED``); clouds are stamped with the host's
clock.

A fakenect dump (``fakenect-record DIR`` from ``libfreenect-bin``, or
:func:`write_fakenect_dump`) plays through libfreenect's own playback library, fakenect,
which stands in for the device behind the same calls and at the recorded pace. Debian's
fakenect (0.5.3) plays only raw 11-bit disparity, which is not registered to the RGB
camera: the source converts it to metres (``raw_to_metres``) and takes the depth camera's
intrinsics for both images. Clouds carry the dump's recorded times. fakenect keeps its place
in the dump in globals, so each source loads a copy of its own; and it ends the process if
a file of the dump is missing, so the dump is checked first (``read_fakenect_index``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import re
import shutil
import sysconfig
import tempfile
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.perception.camera_source import MissingExtraError
from cobench.perception.cloud import PointCloud, check_transform
from cobench.perception.rgbd import MM, rgbd_to_cloud
from cobench.scene.camera import CameraIntrinsics

WIDTH, HEIGHT = 640, 480
DEPTH_BYTES = WIDTH * HEIGHT * 2
RGB_BYTES = WIDTH * HEIGHT * 3

NOMINAL_INTRINSICS = CameraIntrinsics(WIDTH, HEIGHT, 525.0, 525.0, 319.5, 239.5)
"""The Kinect's RGB camera as ROS's drivers assume it uncalibrated: registered depth is in
its frame. Calibrate yours (OpenCV's ``calibrateCamera``) for better clouds."""

TICKS_PER_SECOND = 60_000_000
"""The Kinect's frame clock."""
HALF_FRAME_TICKS = TICKS_PER_SECOND // 60
"""Depth and RGB frames further apart than half a frame (at 30 fps) were not taken together."""

FRAME_TIMEOUT = 10.0
"""Seconds without a frame after which the live camera is taken to have stopped."""

RAW_NO_READING = 2047
"""An 11-bit raw depth pixel without a reading."""
_RAW_SLOPE, _RAW_OFFSET = -0.0030711016, 3.3309495161
"""Raw disparity to inverse depth (1/m), Nicolas Burrus's fit used by OpenKinect's tools."""

DEBIAN_PACKAGE = "libfreenect0.5"
_HINT = (
    f"the Kinect (--camera kinect) needs libfreenect, which has no Python package (the kinect "
    f"extra installs none): sudo apt-get install {DEBIAN_PACKAGE} (Debian, Ubuntu)"
)

_RESOLUTION_MEDIUM = 1  # 640x480
_VIDEO_RGB = 0
_DEPTH_11BIT, _DEPTH_REGISTERED = 0, 4
_DEVICE_CAMERA = 0x02
_LOG_WARNING = 2
_LIBUSB_INTERRUPTED = -10
"""libusb's events were cut short by a signal: not an error, pumped again."""


def raw_to_metres(raw: NDArray[np.integer[Any]]) -> NDArray[np.float64]:
    """11-bit raw disparity as depth along the optical axis (m); 0 where there is none."""
    inverse = raw.astype(np.float64) * _RAW_SLOPE + _RAW_OFFSET
    valid = (raw < RAW_NO_READING) & (inverse > 0)
    metres = np.zeros(raw.shape, dtype=np.float64)
    metres[valid] = 1.0 / inverse[valid]
    return metres


def metres_to_raw(depth: NDArray[np.floating[Any]]) -> NDArray[np.uint16]:
    """Depth (m; 0 or NaN: none) as the nearest 11-bit raw disparity (what a fakenect dump
    holds); depths the fit cannot give (nearer than 0.3 m) have no reading."""
    raw = np.full(depth.shape, RAW_NO_READING, dtype=np.uint16)
    valid = np.isfinite(depth) & (depth > 0)
    value = np.rint((1.0 / depth[valid] - _RAW_OFFSET) / _RAW_SLOPE)
    raw[valid] = np.where((value >= 0) & (value < RAW_NO_READING), value, RAW_NO_READING)
    return raw


# -- fakenect dumps ---------------------------------------------------------------------------

_INDEX_LINE = re.compile(r"^([dra])-(\d+(?:\.\d*)?)-(\d+)\.[A-Za-z0-9]+$")
_HEADERS = {"d": b"P5 640 480 65535\n", "r": b"P6 640 480 255\n"}
_SIZES = {"d": DEPTH_BYTES, "r": RGB_BYTES}


def write_fakenect_dump(
    directory: Path,
    frames: Iterable[tuple[float, NDArray[np.floating[Any]], NDArray[np.uint8]]],
) -> int:
    """Write ``(t, depth in m, RGB)`` frames (640x480) as a fakenect dump in ``directory``, as
    ``fakenect-record`` writes one: raw 11-bit depth (``d-T-TICKS.pgm``) and RGB
    (``r-T-TICKS.ppm``) with the device's timestamps, listed in ``INDEX.txt``. Returns the
    number of frames."""
    directory.mkdir(parents=True, exist_ok=True)
    lines = []
    for t, depth, rgb in frames:
        if depth.shape != (HEIGHT, WIDTH) or rgb.shape != (HEIGHT, WIDTH, 3):
            raise ValueError(
                f"a Kinect frame is {WIDTH}x{HEIGHT}: got depth {depth.shape}, RGB {rgb.shape}"
            )
        ticks = round(t * TICKS_PER_SECOND) % 2**32
        for kind, data in (
            ("d", metres_to_raw(depth).astype("<u2").tobytes()),
            ("r", np.ascontiguousarray(rgb, dtype=np.uint8).tobytes()),
        ):
            name = f"{kind}-{t:.6f}-{ticks}.{'pgm' if kind == 'd' else 'ppm'}"
            (directory / name).write_bytes(_HEADERS[kind] + data)
            lines.append(name)
    (directory / "INDEX.txt").write_text("".join(f"{line}\n" for line in lines))
    return len(lines) // 2


def read_fakenect_index(directory: Path) -> dict[int, float]:
    """The depth frames of a fakenect dump (device timestamp → recorded time, s), after
    checking every frame it lists is there and of the size fakenect plays; ``ValueError``
    (``FileNotFoundError`` for a missing dump) naming the file that is not."""
    index = directory / "INDEX.txt"
    if not index.is_file():
        raise FileNotFoundError(f"no fakenect dump at {directory} (no INDEX.txt)")
    times: dict[int, float] = {}
    for number, line in enumerate(index.read_text().splitlines(), 1):
        if not line.strip():
            continue
        match = _INDEX_LINE.match(line)
        if match is None:
            raise ValueError(f"{index}:{number}: not a fakenect frame name: {line!r}")
        kind, recorded, ticks = match[1], float(match[2]), int(match[3])
        path = directory / line
        if not path.is_file():
            raise FileNotFoundError(f"{index}:{number}: no file {path}")
        if kind in _SIZES:
            data = path.read_bytes()
            header = data.find(b"\n") + 1
            if header == 0 or len(data) - header != _SIZES[kind]:
                what = "11-bit depth" if kind == "d" else "RGB"
                raise ValueError(
                    f"{path}: a fakenect {what} frame is a one-line header and "
                    f"{_SIZES[kind]} bytes ({WIDTH}x{HEIGHT}), got {len(data) - header}"
                )
        if kind == "d":
            times[ticks] = recorded
    if not times:
        raise ValueError(f"{index} lists no depth frames")
    return times


# -- libfreenect ------------------------------------------------------------------------------


class _FrameMode(ctypes.Structure):
    """``freenect_frame_mode`` (its format union as the int it is)."""

    _fields_ = (
        ("reserved", ctypes.c_uint32),
        ("resolution", ctypes.c_int),
        ("format", ctypes.c_int32),
        ("bytes", ctypes.c_int32),
        ("width", ctypes.c_int16),
        ("height", ctypes.c_int16),
        ("data_bits_per_pixel", ctypes.c_int8),
        ("padding_bits_per_pixel", ctypes.c_int8),
        ("framerate", ctypes.c_int8),
        ("is_valid", ctypes.c_int8),
    )


class _Timeval(ctypes.Structure):
    _fields_ = (("tv_sec", ctypes.c_long), ("tv_usec", ctypes.c_long))


FAKENECT_DIRS = tuple(
    Path(lib, "fakenect")
    for lib in (
        f"/usr/lib/{sysconfig.get_config_var('MULTIARCH') or ''}",
        "/usr/lib",
        "/usr/local/lib",
    )
)
"""Where libfreenect's packages put fakenect (Debian's: ``/usr/lib/<multiarch>/fakenect``)."""

_FrameCallback = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint32)


def find_libfreenect(playback: bool = False) -> Path | str:
    """The libfreenect library to load: the system's (its soname), or with ``playback`` its
    fakenect playback library; ``MissingExtraError`` naming the Debian package if absent."""
    if not playback:
        name = ctypes.util.find_library("freenect")
        if name is None:
            raise MissingExtraError(_HINT)
        return name
    for directory in FAKENECT_DIRS:
        for path in sorted(directory.glob("libfreenect.so*")):
            if path.is_file():
                return path
    raise MissingExtraError(f"{_HINT}; its fakenect playback library was not found")


def _bind(library: ctypes.CDLL) -> ctypes.CDLL:
    """Declare the signatures of the calls used."""
    pointer, device = ctypes.c_void_p, [ctypes.c_void_p]
    signatures: dict[str, tuple[Any, list[Any]]] = {
        "freenect_init": (ctypes.c_int, [ctypes.POINTER(pointer), pointer]),
        "freenect_shutdown": (ctypes.c_int, device),
        "freenect_set_log_level": (None, [pointer, ctypes.c_int]),
        "freenect_select_subdevices": (None, [pointer, ctypes.c_int]),
        "freenect_num_devices": (ctypes.c_int, device),
        "freenect_open_device": (ctypes.c_int, [pointer, ctypes.POINTER(pointer), ctypes.c_int]),
        "freenect_close_device": (ctypes.c_int, device),
        "freenect_find_depth_mode": (_FrameMode, [ctypes.c_int, ctypes.c_int]),
        "freenect_find_video_mode": (_FrameMode, [ctypes.c_int, ctypes.c_int]),
        "freenect_set_depth_mode": (ctypes.c_int, [pointer, _FrameMode]),
        "freenect_set_video_mode": (ctypes.c_int, [pointer, _FrameMode]),
        "freenect_set_depth_callback": (None, [pointer, _FrameCallback]),
        "freenect_set_video_callback": (None, [pointer, _FrameCallback]),
        "freenect_start_depth": (ctypes.c_int, device),
        "freenect_start_video": (ctypes.c_int, device),
        "freenect_stop_depth": (ctypes.c_int, device),
        "freenect_stop_video": (ctypes.c_int, device),
        "freenect_process_events_timeout": (
            ctypes.c_int,
            [pointer, ctypes.POINTER(_Timeval)],
        ),
    }
    for name, (restype, argtypes) in signatures.items():
        function = getattr(library, name)
        function.restype, function.argtypes = restype, argtypes
    return library


def _load(playback: bool) -> ctypes.CDLL:
    """libfreenect, or a fresh copy of fakenect (its playback state lives in globals)."""
    found = find_libfreenect(playback)
    try:
        if not playback:
            return _bind(ctypes.CDLL(str(found)))
        with tempfile.TemporaryDirectory(prefix="cobench-fakenect-") as scratch:
            copy = Path(scratch) / "libfreenect.so"
            shutil.copyfile(found, copy)
            return _bind(ctypes.CDLL(str(copy)))  # mapped: the file can go
    except OSError as error:
        raise MissingExtraError(f"{_HINT} ({error})") from error


@dataclass
class _Frame:
    ticks: int
    data: NDArray[Any]


class KinectSource:
    """A Kinect, or a fakenect dump of one, as world-frame clouds.

    Args:
        camera_to_world: the depth camera's pose in the world (4x4, OpenCV axes: x right, y
            down, z forward), e.g. ``CameraPose.table_from_camera``.
        dump: a fakenect dump directory to play instead of the live camera.
        intrinsics: the depth image's pinhole intrinsics (None: :data:`NOMINAL_INTRINSICS`).
        depth: ``"registered"`` (mm, registered to RGB; the live default) or ``"raw"``
            (11-bit disparity; what fakenect plays).
        index: which Kinect, when several are plugged in.
        timeout: seconds to wait for a frame before ``TimeoutError``.
        frame: the clouds' camera name.
    """

    def __init__(
        self,
        camera_to_world: ArrayLike | None,
        *,
        dump: Path | None = None,
        intrinsics: CameraIntrinsics | None = None,
        depth: Literal["registered", "raw"] | None = None,
        index: int = 0,
        timeout: float = FRAME_TIMEOUT,
        frame: str = "kinect",
    ) -> None:
        self.camera_to_world = check_transform(camera_to_world)
        self.intrinsics = intrinsics or NOMINAL_INTRINSICS
        if (self.intrinsics.width, self.intrinsics.height) != (WIDTH, HEIGHT):
            raise ValueError(
                f"the Kinect's images are {WIDTH}x{HEIGHT}, the intrinsics given are "
                f"{self.intrinsics.width}x{self.intrinsics.height}"
            )
        self.depth = depth or ("raw" if dump is not None else "registered")
        if dump is not None and self.depth != "raw":
            raise ValueError("fakenect plays raw 11-bit depth only: depth='raw' for a dump")
        self.dump, self.timeout, self.frame = dump, timeout, frame
        self._times = read_fakenect_index(dump) if dump is not None else None
        self._lib = _load(playback=dump is not None)
        self._previous_path = os.environ.get("FAKENECT_PATH")
        if dump is not None:  # fakenect reads it when it starts playing
            os.environ["FAKENECT_PATH"] = str(dump.resolve())
        self._last_t = -np.inf
        self._context = ctypes.c_void_p()
        self._device = ctypes.c_void_p()
        self._depth: _Frame | None = None
        self._video: _Frame | None = None
        self._ended = False
        self._closed = False
        # Kept referenced: libfreenect calls them for as long as the device is open.
        self._callbacks = (_FrameCallback(self._on_depth), _FrameCallback(self._on_video))
        try:
            self._open(index)
        except Exception:
            self.close()
            raise

    def _open(self, index: int) -> None:
        lib = self._lib
        if lib.freenect_init(ctypes.byref(self._context), None) < 0:
            self._context = ctypes.c_void_p()
            raise RuntimeError("libfreenect could not start (freenect_init failed)")
        lib.freenect_set_log_level(self._context, _LOG_WARNING)
        lib.freenect_select_subdevices(self._context, _DEVICE_CAMERA)
        count = lib.freenect_num_devices(self._context)
        if count <= index:
            raise RuntimeError(
                f"no Kinect number {index}: libfreenect sees {max(count, 0)} (is it plugged in "
                f"and powered, and may this user open it? {DEBIAN_PACKAGE}'s udev rules)"
            )
        if lib.freenect_open_device(self._context, ctypes.byref(self._device), index) < 0:
            self._device = ctypes.c_void_p()
            raise RuntimeError(
                f"could not open Kinect number {index} (is another program using it?)"
            )
        depth_format = _DEPTH_REGISTERED if self.depth == "registered" else _DEPTH_11BIT
        depth_mode = lib.freenect_find_depth_mode(_RESOLUTION_MEDIUM, depth_format)
        video_mode = lib.freenect_find_video_mode(_RESOLUTION_MEDIUM, _VIDEO_RGB)
        if not (depth_mode.is_valid and video_mode.is_valid):
            raise RuntimeError("this libfreenect has no 640x480 depth and RGB modes")
        if lib.freenect_set_depth_mode(self._device, depth_mode) < 0:
            raise RuntimeError(f"the Kinect refused the {self.depth} depth mode")
        if lib.freenect_set_video_mode(self._device, video_mode) < 0:
            raise RuntimeError("the Kinect refused the RGB video mode")
        lib.freenect_set_depth_callback(self._device, self._callbacks[0])
        lib.freenect_set_video_callback(self._device, self._callbacks[1])
        if lib.freenect_start_depth(self._device) < 0 or lib.freenect_start_video(self._device) < 0:
            raise RuntimeError("the Kinect would not start streaming")

    def _on_depth(self, _device: int | None, data: int | None, ticks: int) -> None:
        if data:  # libfreenect's buffer, reused for the next frame: copied
            buffer = ctypes.cast(data, ctypes.POINTER(ctypes.c_uint16))
            self._depth = _Frame(ticks, np.ctypeslib.as_array(buffer, (HEIGHT, WIDTH)).copy())

    def _on_video(self, _device: int | None, data: int | None, ticks: int) -> None:
        if data:
            buffer = ctypes.cast(data, ctypes.POINTER(ctypes.c_uint8))
            self._video = _Frame(ticks, np.ctypeslib.as_array(buffer, (HEIGHT, WIDTH, 3)).copy())

    def __call__(self) -> PointCloud | None:
        """The next cloud; None at the end of a dump; ``TimeoutError`` if the live camera
        sends no frame for ``timeout`` seconds."""
        deadline = time.monotonic() + self.timeout
        wait = _Timeval(0, 100_000)
        while not (self._closed or self._ended):
            pair = self._pair()
            if pair is not None:
                return self._cloud(*pair)
            status = self._lib.freenect_process_events_timeout(self._context, ctypes.byref(wait))
            if status < 0 and status != _LIBUSB_INTERRUPTED:
                if self.dump is None:
                    raise RuntimeError("the Kinect stopped sending (libfreenect's events failed)")
                self._ended = True  # fakenect: the end of the dump
            elif time.monotonic() > deadline:
                raise TimeoutError(f"no frame from the Kinect in {self.timeout} s")
        return None

    def _pair(self) -> tuple[_Frame, _Frame] | None:
        """The newest depth and RGB frames if they were taken together; the older of two
        taken apart is dropped (its partner has gone)."""
        depth, video = self._depth, self._video
        if depth is None or video is None:
            return None
        apart = (depth.ticks - video.ticks + 2**31) % 2**32 - 2**31  # the clock wraps
        if abs(apart) > HALF_FRAME_TICKS:
            if apart < 0:
                self._depth = None
            else:
                self._video = None
            return None
        self._depth = self._video = None
        return depth, video

    def _cloud(self, depth: _Frame, video: _Frame) -> PointCloud:
        # The dump's recorded time, or the host's clock; never going back (the tracker
        # refuses an older cloud).
        if self._times is None:
            t = time.time()
        else:
            t = self._times.get(depth.ticks, max(self._last_t, 0.0))
        t = self._last_t = max(t, self._last_t)
        metres = raw_to_metres(depth.data) if self.depth == "raw" else depth.data
        return rgbd_to_cloud(
            metres,
            self.intrinsics,
            self.camera_to_world,
            video.data,
            t=t,
            frame=self.frame,
            depth_scale=MM,
        )

    def close(self) -> None:
        """Stop streaming and let the device go (once)."""
        if self._closed:
            return
        self._closed = True
        lib = self._lib
        if self._device:
            lib.freenect_stop_depth(self._device)
            lib.freenect_stop_video(self._device)
            lib.freenect_close_device(self._device)
        if self._context:
            lib.freenect_shutdown(self._context)
        if self.dump is not None:
            if self._previous_path is None:
                os.environ.pop("FAKENECT_PATH", None)
            else:
                os.environ["FAKENECT_PATH"] = self._previous_path
