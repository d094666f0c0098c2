"""Camera-to-table calibration on the virtual Kinect's images of a ChArUco board placed in
the MuJoCo workbench at known poses: within 5 mm and 0.5 degrees of the camera's true pose,
and a clear refusal when the board is not seen or is too oblique."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cobench.perception.calibration import (
    MAX_OBLIQUITY_DEG,
    BoardSpec,
    CalibrationError,
    CameraPose,
    board_image,
    estimate_camera_pose,
)
from cobench.scene.camera import CameraIntrinsics
from cobench.sim.calibration_board import board_pose, render_with_board

SPEC = BoardSpec()


def _view(pose: Any, seed: int = 0) -> tuple[Any, Any, Any, CameraIntrinsics]:
    rgb, depth, truth, k = render_with_board(board_image(SPEC, 2000.0), SPEC.size, pose, seed=seed)
    return rgb, depth, truth, k


def _errors(found: CameraPose, truth: Any) -> tuple[float, float]:
    millimetres = float(np.linalg.norm(found.position - truth[:3, 3])) * 1000
    turn = found.rotation.T @ truth[:3, :3]
    degrees = math.degrees(math.acos(max(-1.0, min(1.0, (float(np.trace(turn)) - 1) / 2))))
    return millimetres, degrees


# Flat in three places and turns (an arm or a block over part of it in some), and leaning.
POSES = [
    (-0.27, 0.05, 0.0, 0.0),
    (-0.10, -0.10, -30.0, 0.0),
    (-0.30, -0.15, 5.0, 0.0),
    (-0.27, 0.05, 0.0, 20.0),
    (-0.15, 0.0, 15.0, 45.0),
]


@pytest.mark.parametrize(("x", "y", "yaw", "tilt"), POSES)
def test_the_camera_is_found_within_5_mm_and_half_a_degree(
    x: float, y: float, yaw: float, tilt: float
) -> None:
    pose = board_pose(x, y, math.radians(yaw), math.radians(tilt))
    rgb, depth, truth, intrinsics = _view(pose, seed=round(abs(x * y) * 1e4))
    found = estimate_camera_pose(rgb, intrinsics, SPEC, pose, depth)
    millimetres, degrees = _errors(found, truth)
    assert millimetres <= 5.0, (millimetres, degrees, found)
    assert degrees <= 0.5, (millimetres, degrees, found)
    assert found.corners >= 20
    assert found.reprojection < 0.5
    assert found.depth_points > 1000


def test_the_corners_alone_fix_the_tilt_worse_than_with_depth() -> None:
    """Why the depth is used: a board seen from straight above is nearly fronto-parallel."""
    pose = board_pose(-0.27, 0.05)
    rgb, depth, truth, intrinsics = _view(pose)
    corners_only = _errors(estimate_camera_pose(rgb, intrinsics, SPEC, pose), truth)
    with_depth = _errors(estimate_camera_pose(rgb, intrinsics, SPEC, pose, depth), truth)
    assert with_depth[0] < corners_only[0]
    assert with_depth[1] < corners_only[1]


def test_a_board_out_of_view_or_too_oblique_is_refused_saying_so() -> None:
    away = board_pose(2.5, 0.05)  # off the table, out of the camera's view
    rgb, depth, _, intrinsics = _view(away)
    with pytest.raises(CalibrationError, match=r"not seen: 0 of its 40 corners found"):
        estimate_camera_pose(rgb, intrinsics, SPEC, away, depth)
    steep = board_pose(-0.27, 0.05, tilt=math.radians(55.0))
    rgb, depth, _, intrinsics = _view(steep)
    expected = rf"too oblique: 5[4-6] degrees .* at most {MAX_OBLIQUITY_DEG:.0f}"
    with pytest.raises(CalibrationError, match=expected):
        estimate_camera_pose(rgb, intrinsics, SPEC, steep, depth)
    with pytest.raises(CalibrationError, match="expected a 640 x 480 colour image"):
        estimate_camera_pose(rgb[:100], intrinsics, SPEC, steep)


def test_a_pose_file_is_read_back_as_written(tmp_path: Path) -> None:
    pose = board_pose(-0.10, -0.10, math.radians(-30.0))
    rgb, depth, _, intrinsics = _view(pose)
    found = estimate_camera_pose(rgb, intrinsics, SPEC, pose, depth)
    path = tmp_path / "camera.yaml"
    path.write_text(found.to_yaml())
    again = CameraPose.from_yaml(path)
    np.testing.assert_allclose(again.table_from_camera, found.table_from_camera, atol=1e-6)
    path.write_text("position: [1, 2]\norientation_xyzw: [0, 0, 0, 1]\n")
    with pytest.raises(ValueError, match="position must be 3 numbers"):
        CameraPose.from_yaml(path)
    path.write_text("position: [1, 2, 3]\norientation_xyzw: [0, 0, 0, 2]\n")
    with pytest.raises(ValueError, match="unit quaternion"):
        CameraPose.from_yaml(path)


def test_bad_boards_are_refused() -> None:
    with pytest.raises(ValueError, match="at least 3 x 3 squares"):
        BoardSpec(squares=(2, 6))
    with pytest.raises(ValueError, match="smaller than the squares"):
        BoardSpec(square=0.04, marker=0.05)


def _cobench(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cobench", *args], capture_output=True, text=True, timeout=300
    )


def test_the_commands_print_a_board_and_calibrate_the_virtual_kinect(tmp_path: Path) -> None:
    import cv2

    png = tmp_path / "board.png"
    made = _cobench("calibrate", "board", str(png), "--dpi", "100")
    assert made.returncode == 0, made.stderr
    assert "54 x 36 cm at 100 dpi" in made.stdout
    printed = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
    _corners, ids, _, _ = cv2.aruco.CharucoDetector(SPEC.board()).detectBoard(printed)
    assert ids is not None
    assert len(ids) == 40
    out = tmp_path / "camera.yaml"
    done = _cobench("calibrate", "camera", "--sim", "--board-at=-0.1,-0.1,-30", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "against the virtual Kinect's true pose" in done.stdout
    assert CameraPose.from_yaml(out).position[2] == pytest.approx(1.7, abs=0.005)
    unseen = _cobench("calibrate", "camera", "--sim", "--board-at=2.5,0", "--out", str(out))
    assert unseen.returncode == 2
    assert "the board is not seen" in unseen.stderr
    no_intrinsics = _cobench(
        "calibrate", "camera", "--image", str(png), "--board-at=0,0", "--out", str(out)
    )
    assert no_intrinsics.returncode == 2
    assert "--image needs --intrinsics" in no_intrinsics.stderr
