"""The live camera sources' shared parts: depth and colour images to a world-frame cloud (as
the simulated Kinect makes it), frames of the wrong size refused, the ``--camera`` forms,
the calibration file, and the messages when a camera's SDK is missing."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

from cobench.apps.cli.parser import build_parser
from cobench.apps.cli.parser import main as cli_main
from cobench.perception import HandTracker, TrackerParams
from cobench.perception import kinect as kinect_module
from cobench.perception.calibration import CameraPose
from cobench.perception.camera_source import (
    CameraSpec,
    MissingExtraError,
    camera_transform,
    check_camera,
    parse_camera,
)
from cobench.perception.kinect import KinectSource
from cobench.perception.realsense import RealSenseSource
from cobench.perception.rgbd import rgbd_to_cloud
from cobench.perception.ros_source import RosCloudSource
from cobench.scene.camera import CameraIntrinsics

if TYPE_CHECKING:
    from conftest import SimFrame  # the sim_frames fixture's frames


def write_pose(path: Path, camera_to_world: np.ndarray) -> Path:
    """A calibration file as ``cobench calibrate camera`` writes it."""
    path.write_text(CameraPose(camera_to_world, 40, 0.1, 0.0, 1000).to_yaml())
    return path


# -- depth and colour images to a cloud -------------------------------------------------------


def test_metric_depth_and_colour_give_the_simulated_kinects_cloud(
    sim_frames: list[SimFrame],
) -> None:
    frame = sim_frames[0]
    cloud = rgbd_to_cloud(
        frame.depth, frame.intrinsics, frame.camera_to_world, frame.rgb, t=frame.t, frame="k"
    )
    assert len(cloud) == len(frame.cloud)
    np.testing.assert_allclose(cloud.xyz, frame.cloud.xyz, atol=1e-5)
    assert np.array_equal(cloud.rgb, frame.cloud.rgb)
    assert (cloud.t, cloud.frame) == (frame.t, "k")
    viewpoint = tuple(float(v) for v in frame.camera_to_world[:3, 3])
    found = HandTracker(TrackerParams(viewpoint=viewpoint)).update(cloud)  # type: ignore[arg-type]
    assert found is not None
    assert np.linalg.norm(found.position[:2] - frame.hand[:2]) < 0.01


def test_millimetre_depth_is_within_half_a_millimetre_along_each_ray(
    sim_frames: list[SimFrame],
) -> None:
    frame = sim_frames[0]
    millimetres = np.rint(frame.depth * 1000).astype(np.uint16)
    cloud = rgbd_to_cloud(millimetres, frame.intrinsics, frame.camera_to_world, frame.rgb, t=0)
    assert len(cloud) == len(frame.cloud)
    ours, theirs = frame.camera_frame(cloud.xyz), frame.camera_frame(frame.cloud.xyz)
    assert np.abs(ours[:, 2] - theirs[:, 2]).max() <= 0.0005 + 1e-5  # float32 points
    np.testing.assert_allclose(ours[:, :2] / ours[:, 2:], theirs[:, :2] / theirs[:, 2:], atol=1e-6)


def test_the_calibration_moves_camera_frame_points_into_the_world() -> None:
    k = CameraIntrinsics(4, 3, 2.0, 2.0, 1.5, 1.0)
    depth = np.zeros((3, 4), dtype=np.float32)
    depth[1, 1], depth[2, 3] = 1.0, 2.0  # no reading elsewhere
    in_camera = rgbd_to_cloud(depth, k, None, t=0.0)
    assert in_camera.xyz.tolist() == [[-0.25, 0.0, 1.0], [1.5, 1.0, 2.0]]
    assert in_camera.rgb.tolist() == [[0, 0, 0], [0, 0, 0]]
    overhead = np.array([[1, 0, 0, 0.2], [0, -1, 0, 0.0], [0, 0, -1, 1.7], [0, 0, 0, 1.0]])
    on_table = rgbd_to_cloud(depth, k, overhead, t=0.0)
    np.testing.assert_allclose(on_table.xyz, [[-0.05, 0.0, 0.7], [1.7, -1.0, -0.3]], atol=1e-6)
    with pytest.raises(ValueError, match="rigid transform"):
        rgbd_to_cloud(depth, k, np.ones((4, 4)), t=0.0)


def test_colour_from_another_camera_is_taken_where_each_point_lands() -> None:
    """A colour camera 5 cm to the right of the depth camera sees a wall 1 m away 25 pixels
    (f = 500) further left: depth column c takes colour column c - 25, and the columns
    whose points land outside the colour image have no point."""
    k = CameraIntrinsics(100, 20, 500.0, 500.0, 49.5, 9.5)
    depth = np.full((20, 100), 1.0)
    colour = np.zeros((20, 100, 3), dtype=np.uint8)
    colour[..., 0] = np.arange(100, dtype=np.uint8)
    shift = np.eye(4)
    shift[0, 3] = -0.05  # a point's x in the colour camera's frame
    cloud = rgbd_to_cloud(depth, k, None, colour, t=0.0, colour_intrinsics=k, depth_to_colour=shift)
    assert len(cloud) == 20 * 75
    columns = np.rint(cloud.xyz[:, 0] / cloud.xyz[:, 2] * 500 + 49.5)
    assert np.array_equal(cloud.rgb[:, 0], columns - 25)


def test_frames_of_the_wrong_size_are_refused_naming_both_sizes(
    sim_frames: list[SimFrame],
) -> None:
    frame = sim_frames[0]
    with pytest.raises(ValueError, match=r"depth image is 320x240 pixels, expected 640x480"):
        rgbd_to_cloud(frame.depth[::2, ::2], frame.intrinsics, None, t=0.0)
    with pytest.raises(ValueError, match=r"colour image is 640x240 pixels, expected 640x480"):
        rgbd_to_cloud(frame.depth, frame.intrinsics, None, frame.rgb[:240], t=0.0)
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8 RGB"):
        rgbd_to_cloud(frame.depth, frame.intrinsics, None, frame.rgb[..., 0], t=0.0)


# -- the --camera forms -----------------------------------------------------------------------


def test_the_camera_forms_parse() -> None:
    assert parse_camera("realsense") == CameraSpec("realsense")
    assert parse_camera("realsense:take.db3") == CameraSpec("realsense", path=Path("take.db3"))
    assert parse_camera("kinect") == CameraSpec("kinect")
    assert parse_camera("kinect:dump") == CameraSpec("kinect", path=Path("dump"))
    assert parse_camera("mcap:s.mcap") == CameraSpec("mcap", path=Path("s.mcap"))
    assert parse_camera("sim") == CameraSpec("sim")
    ros = parse_camera("ros:ws://127.0.0.1:9090/camera/depth/color/points")
    assert (ros.url, ros.topic) == ("ws://127.0.0.1:9090", "/camera/depth/color/points")
    assert parse_camera("ros:wss://robot.local/points").url == "wss://robot.local:9090"
    for bad in ("webcam", "mcap", "mcap:", "sim:x", "ros:"):
        with pytest.raises(ValueError, match=r"expected realsense\[:RECORDING\], kinect"):
            parse_camera(bad)
    for bad in (
        "ros:http://h:9090/points",
        "ros:ws://h:9090",
        "ros:ws://h:9090/1x",
        "ros:ws://h:x/p",
    ):
        with pytest.raises(ValueError, match=r"expected ros:ws://HOST:PORT/TOPIC"):
            parse_camera(bad)


def test_the_node_takes_the_camera_forms_and_refuses_others(
    capsys: pytest.CaptureFixture[str],
) -> None:
    parser = build_parser()
    args = parser.parse_args(
        ["node", "hand-tracker", "--camera", "realsense", "--calibration", "c.yaml"]
    )
    assert (args.camera, args.calibration) == (CameraSpec("realsense"), Path("c.yaml"))
    args = parser.parse_args(
        ["node", "hand-tracker", "--camera", "kinect", "--intrinsics", "580,580,320,240"]
    )
    assert args.intrinsics == (580.0, 580.0, 320.0, 240.0)
    args = parser.parse_args(["node", "hand-tracker", "--mcap", "s.mcap"])  # the old spelling
    assert (args.camera, args.mcap) == (None, Path("s.mcap"))
    for bad in (
        ["--camera", "webcam"],
        ["--camera", "sim", "--sim"],
        ["--camera", "kinect", "--intrinsics", "1,2"],
    ):
        with pytest.raises(SystemExit) as refused:
            parser.parse_args(["node", "hand-tracker", *bad])
        assert refused.value.code == 2
    errors = capsys.readouterr().err
    assert "argument --camera: expected realsense[:RECORDING], kinect[:DUMP]" in errors
    assert "not allowed with argument" in errors
    assert "expected FX,FY,CX,CY" in errors


# -- the calibration file ---------------------------------------------------------------------


def test_a_realsense_or_kinect_needs_a_calibration_file_that_parses(tmp_path: Path) -> None:
    pose = np.array([[1, 0, 0, 0.1], [0, -1, 0, 0.0], [0, 0, -1, 1.7], [0, 0, 0, 1.0]])
    good = write_pose(tmp_path / "camera.yaml", pose)
    np.testing.assert_allclose(camera_transform(CameraSpec("kinect"), good), pose, atol=1e-6)
    for kind in ("realsense", "kinect"):
        with pytest.raises(ValueError, match=f"--camera {kind} needs --calibration FILE"):
            camera_transform(CameraSpec(kind), None)  # type: ignore[arg-type]
    assert camera_transform(CameraSpec("ros", url="ws://h:1", topic="/p"), None) is None
    assert camera_transform(CameraSpec("mcap", path=Path("s.mcap")), None) is None
    broken = tmp_path / "broken.yaml"
    broken.write_text("position: [0.1, 0.0\norientation_xyzw: nope\n")
    with pytest.raises(ValueError, match=f"{broken} is not a camera pose file"):
        camera_transform(CameraSpec("realsense"), broken)
    with pytest.raises(ValueError, match="is not a camera pose file"):
        camera_transform(CameraSpec("kinect"), tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="the simulated Kinect knows its own pose"):
        camera_transform(CameraSpec("sim"), good)


def test_the_node_refuses_a_calibration_that_does_not_parse_before_anything_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "camera.yaml"
    broken.write_text(": not yaml : [")
    code = cli_main(
        [
            "node",
            "hand-tracker",
            "--camera",
            "kinect",
            "--calibration",
            str(broken),
            "--listen",
            "tcp/127.0.0.1:0",
        ]
    )
    assert code == 2
    err = capsys.readouterr()
    assert f"{broken} is not a camera pose file" in err.err
    assert "ready" not in err.out


# -- a camera's SDK missing -------------------------------------------------------------------


def test_a_missing_sdk_names_the_extra_to_install(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # import fails as if not installed
    monkeypatch.setitem(sys.modules, "roslibpy", None)
    expected = r"--camera realsense\) needs the realsense extra: pip install 'cobench\[realsense\]'"
    with pytest.raises(MissingExtraError, match=expected):
        RealSenseSource(np.eye(4))
    with pytest.raises(MissingExtraError, match=expected):
        check_camera(CameraSpec("realsense"))
    expected = r"needs the ros extra: pip install 'cobench\[ros\]'"
    with pytest.raises(MissingExtraError, match=expected):
        RosCloudSource("ws://127.0.0.1:9", "/points")
    monkeypatch.setattr(kinect_module.ctypes.util, "find_library", lambda name: None)
    monkeypatch.setattr(kinect_module, "FAKENECT_DIRS", (tmp_path,))
    expected = r"needs libfreenect, .*sudo apt-get install libfreenect0\.5"
    with pytest.raises(MissingExtraError, match=expected):
        KinectSource(np.eye(4))
    with pytest.raises(MissingExtraError, match=expected):
        check_camera(CameraSpec("kinect"))
    with pytest.raises(MissingExtraError, match="fakenect playback library"):
        kinect_module.find_libfreenect(playback=True)


def test_the_node_says_which_extra_is_missing_and_starts_nothing(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    pose = write_pose(tmp_path / "camera.yaml", np.eye(4))
    code = cli_main(
        [
            "node",
            "hand-tracker",
            "--camera",
            "realsense",
            "--calibration",
            str(pose),
            "--listen",
            "tcp/127.0.0.1:0",
        ]
    )
    assert code == 2
    out = capsys.readouterr()
    assert "needs the realsense extra: pip install 'cobench[realsense]'" in out.err
    assert "ready" not in out.out
