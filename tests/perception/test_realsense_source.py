"""The RealSense source without a camera: the simulated Kinect's frames go into the SDK's own
software device (a depth and a colour sensor with the simulator's intrinsics), recorded by
the SDK's recorder, and come back through the pipeline the live source uses (the SDK's
playback stands in for the device): the same clouds as the simulator's, within the depth's
millimetre steps, on the table by the calibration, and the hand where it is."""

from __future__ import annotations

import gc
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import astuple
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from prochelpers import loopback

from cobench.perception import HandTracker, TrackerParams
from cobench.perception.calibration import CameraPose
from cobench.perception.realsense import RealSenseSource
from cobench.runtime.codec import decode
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions
from cobench.scene.camera import CameraIntrinsics

if TYPE_CHECKING:
    from conftest import SimFrame  # the sim_frames fixture's frames

# In the dev extra where the SDK has wheels (Linux x86_64, as CI): skipped only elsewhere.
rs = pytest.importorskip("pyrealsense2", reason="pyrealsense2 has no wheel for this platform")

FRAME_MS = 1000 / 30


def _stream(kind: Any, uid: int, fmt: Any, bpp: int, k: CameraIntrinsics) -> Any:
    intrinsics = rs.intrinsics()
    intrinsics.width, intrinsics.height = k.width, k.height
    intrinsics.fx, intrinsics.fy, intrinsics.ppx, intrinsics.ppy = k.fx, k.fy, k.cx, k.cy
    intrinsics.model, intrinsics.coeffs = rs.distortion.none, [0.0] * 5
    stream = rs.video_stream()
    stream.type, stream.index, stream.uid = kind, 0, uid
    stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = (
        k.width,
        k.height,
        30,
        bpp,
        fmt,
    )
    stream.intrinsics = intrinsics
    return stream


def record(directory: Path, frames: Sequence[SimFrame], t0: float = 1000.0) -> Path:
    """The frames as a RealSense recording: depth in millimetres (z16) and rgb8 colour from
    a software device with the simulator's intrinsics, the colour sensor at the depth
    sensor's place; frame k stamped ``t0 + k / 30`` s."""
    k = frames[0].intrinsics
    device = rs.software_device()
    depth_sensor, colour_sensor = device.add_sensor("Depth"), device.add_sensor("Color")
    depth_profile = depth_sensor.add_video_stream(_stream(rs.stream.depth, 0, rs.format.z16, 2, k))
    colour_profile = colour_sensor.add_video_stream(
        _stream(rs.stream.color, 1, rs.format.rgb8, 3, k)
    )
    depth_sensor.add_read_only_option(rs.option.depth_units, 0.001)
    same_place = rs.extrinsics()
    same_place.rotation, same_place.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
    depth_profile.register_extrinsics_to(colour_profile, same_place)
    device.register_info(rs.camera_info.serial_number, "cobench-sim")
    device.create_matcher(rs.matchers.default)
    path = directory / "kinect.db3"
    try:
        recorder = rs.recorder(str(path), device)
    except RuntimeError:  # SDKs before rosbag2 record ROS 1 bags
        path = directory / "kinect.bag"
        recorder = rs.recorder(str(path), device)
    sensors = recorder.query_sensors()
    for sensor in sensors:
        sensor.open(sensor.get_stream_profiles()[0])
        sensor.start(lambda frame: None)
    kept = []  # the SDK reads the pixels later, from another thread
    for n, frame in enumerate(frames, 1):
        stamp = t0 * 1000 + (n - 1) * FRAME_MS
        millimetres = np.rint(frame.depth * 1000).astype(np.uint16)
        for sensor, profile, pixels, bpp in (
            (depth_sensor, depth_profile, millimetres, 2),
            (colour_sensor, colour_profile, np.ascontiguousarray(frame.rgb), 3),
        ):
            video = rs.software_video_frame()
            video.pixels, video.bpp, video.stride = pixels, bpp, k.width * bpp
            video.timestamp, video.frame_number = stamp, n
            video.domain = rs.timestamp_domain.system_time
            video.profile = profile.as_video_stream_profile()
            kept.append(pixels)
            sensor.on_video_frame(video)
    time.sleep(0.2)
    for sensor in sensors:
        sensor.stop()
        sensor.close()
    del recorder, sensors, sensor
    gc.collect()  # the recording is written out when the recorder goes
    assert path.is_file()
    return path


@pytest.fixture(scope="module")
def recording(sim_frames: list[SimFrame], tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record(tmp_path_factory.mktemp("realsense"), sim_frames)


def test_a_recording_plays_through_the_pipeline_as_the_simulators_clouds(
    recording: Path, sim_frames: list[SimFrame]
) -> None:
    source = RealSenseSource(sim_frames[0].camera_to_world, recording=recording)
    try:
        clouds = []
        while (cloud := source()) is not None:
            clouds.append(cloud)
        assert source() is None
    finally:
        source.close()
    assert astuple(source.depth_intrinsics) == pytest.approx(astuple(sim_frames[0].intrinsics))
    assert source.depth_scale == pytest.approx(0.001)
    assert len(clouds) == len(sim_frames)
    for n, (cloud, frame) in enumerate(zip(clouds, sim_frames, strict=True)):
        assert cloud.t == pytest.approx(1000.0 + n / 30, abs=1e-4)
        assert cloud.frame == "realsense"
        assert len(cloud) == len(frame.cloud)
        # The same rays, each within the half millimetre the depth is rounded to.
        ours, theirs = frame.camera_frame(cloud.xyz), frame.camera_frame(frame.cloud.xyz)
        assert np.abs(ours[:, 2] - theirs[:, 2]).max() <= 0.0005 + 1e-5
        np.testing.assert_allclose(
            ours[:, :2] / ours[:, 2:], theirs[:, :2] / theirs[:, 2:], atol=1e-5
        )
        assert np.array_equal(cloud.rgb, frame.cloud.rgb)
        viewpoint = tuple(float(v) for v in frame.camera_to_world[:3, 3])
        found = HandTracker(TrackerParams(viewpoint=viewpoint)).update(cloud)  # type: ignore[arg-type]
        assert found is not None
        assert np.linalg.norm(found.position - frame.hand) < 0.015


def test_the_calibration_places_the_cloud(recording: Path, sim_frames: list[SimFrame]) -> None:
    """Without the camera's pose the points stay in its frame (z along the optical axis)."""
    source = RealSenseSource(None, recording=recording)
    try:
        cloud = source()
    finally:
        source.close()
    assert cloud is not None
    expected = sim_frames[0].camera_frame(sim_frames[0].cloud.xyz)
    np.testing.assert_allclose(cloud.xyz, expected, atol=0.0006)


def test_a_missing_recording_is_refused(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no RealSense recording at"):
        RealSenseSource(np.eye(4), recording=tmp_path / "none.db3")


def test_the_node_tracks_the_hand_in_a_recording(
    recording: Path, sim_frames: list[SimFrame], tmp_path: Path
) -> None:
    """``cobench node hand-tracker --camera realsense:FILE --calibration FILE`` end to end,
    over a Zenoh bus: a hand message a frame, where the glove is, then exit 0."""
    pose = tmp_path / "camera.yaml"
    pose.write_text(CameraPose(sim_frames[0].camera_to_world, 40, 0.1, 0.0, 1000).to_yaml())
    endpoint = loopback()
    got: list[Any] = []
    with ZenohBus(ZenohOptions(listen=(endpoint,))) as bus:
        bus.subscribe("/hand/position", lambda payload: got.append(decode(payload)))
        node = subprocess.run(
            [
                sys.executable,
                "-m",
                "cobench",
                "node",
                "hand-tracker",
                "--camera",
                f"realsense:{recording}",
                "--calibration",
                str(pose),
                "--speed",
                "0.05",  # a frame every 0.7 s: the last ones are sent once we are linked
                "--connect",
                endpoint,
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        time.sleep(0.2)
    assert node.returncode == 0, node.stderr
    assert "end of the RealSense camera" in node.stdout
    assert got, node.stdout
    last = got[-1]
    assert last["confidence"] > 0
    point = np.array([last["point"][axis] for axis in "xyz"])
    assert np.linalg.norm(point - sim_frames[-1].hand) < 0.015


def test_a_live_camera_that_is_not_there_is_said() -> None:
    with pytest.raises(RuntimeError, match=r"could not start a RealSense camera: .*plugged in"):
        RealSenseSource(np.eye(4), serial="cobench-no-such-camera")
