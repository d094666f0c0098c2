"""The ``cobench calibrate board`` and ``cobench calibrate camera`` commands: a printable
ChArUco board, and the camera's pose in the table frame from an image of it."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any


def add_parser(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``calibrate`` on the ``cobench`` parser."""
    calibrate = commands.add_parser(
        "calibrate",
        help="the camera's pose in the table frame, from a printed ChArUco board",
        description="board: write the board to print. camera: find the printed board, laid "
        "at a known place on the table, in the camera's colour image (and depth, when given: "
        "the board's tilt and distance come from its plane) and write the camera's pose in "
        "the table frame to a YAML file.",
    )
    what = calibrate.add_subparsers(dest="what", metavar="WHAT", required=True)
    board = what.add_parser("board", help="write the board as a PNG to print")
    board.add_argument("out", type=Path, help="the PNG")
    board.add_argument("--dpi", type=float, default=150.0, help="print resolution (150)")
    _board_arguments(board)
    board.set_defaults(handler=run_board)

    camera = what.add_parser("camera", help="the camera's pose from an image of the board")
    camera.add_argument(
        "--board-at",
        required=True,
        metavar="X,Y[,YAW[,TILT]]",
        help="where the board's first corner (the printed top left) lies on the table (m), "
        "its turn about the vertical and its tilt about its own x axis (degrees)",
    )
    camera.add_argument("--out", type=Path, required=True, help="the YAML file to write")
    source = camera.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--sim", action="store_true", help="the virtual Kinect, the board in the workbench"
    )
    source.add_argument("--image", type=Path, help="the camera's colour image (PNG, JPEG)")
    camera.add_argument("--depth", type=Path, help="with --image: its depth (.npy, metres)")
    camera.add_argument(
        "--intrinsics", metavar="FX,FY,CX,CY", help="with --image: the camera's (pixels)"
    )
    _board_arguments(camera)
    camera.set_defaults(handler=run_camera)


def _board_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--squares", default="9x6", help="columns x rows of squares (9x6)")
    parser.add_argument("--square", type=float, default=0.06, help="square side (m, 0.06)")
    parser.add_argument("--marker", type=float, default=0.045, help="marker side (m, 0.045)")


def _spec(args: argparse.Namespace) -> Any:
    from cobench.perception.calibration import BoardSpec

    try:
        columns, rows = (int(part) for part in args.squares.lower().split("x"))
    except ValueError:
        raise ValueError(f"--squares must be COLUMNSxROWS (9x6), got {args.squares!r}") from None
    return BoardSpec((columns, rows), args.square, args.marker)


def _numbers(text: str, option: str, lengths: tuple[int, ...]) -> list[float]:
    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in lengths or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{option} expects {' or '.join(map(str, lengths))} numbers, got {text!r}")
    return values


def run_board(args: argparse.Namespace) -> int:
    """``cobench calibrate board OUT.png``."""
    from cobench.perception.calibration import board_image

    try:
        spec = _spec(args)
        image = board_image(spec, args.dpi / 0.0254)
        _write_png(args.out, image)
    except (ValueError, OSError) as error:
        print(f"cobench calibrate board: {error}", file=sys.stderr)
        return 2
    width, height = spec.size
    print(
        f"{args.out}: a {spec.squares[0]} x {spec.squares[1]} ChArUco board "
        f"({spec.dictionary}), {width * 100:.0f} x {height * 100:.0f} cm at {args.dpi:g} dpi: "
        "print it at 100 % scale and check a square measures "
        f"{spec.square * 1000:.0f} mm"
    )
    return 0


def run_camera(args: argparse.Namespace) -> int:
    """``cobench calibrate camera``: exit 0 with the pose written, 2 if it cannot be made."""
    from cobench.perception.calibration import CalibrationError, estimate_camera_pose

    try:
        spec = _spec(args)
        at = _numbers(args.board_at, "--board-at", (2, 3, 4))
        x, y = at[0], at[1]
        yaw, tilt = (math.radians(v) for v in [*at[2:], 0.0, 0.0][:2])
        pose = _board_pose(x, y, yaw, tilt)
        rgb, depth, intrinsics, truth = _images(args, spec, pose)
        found = estimate_camera_pose(rgb, intrinsics, spec, pose, depth)
        args.out.write_text(found.to_yaml())
    except (CalibrationError, ValueError, OSError) as error:
        print(f"cobench calibrate camera: {error}", file=sys.stderr)
        return 2
    position = ", ".join(f"{v:.4f}" for v in found.position)
    print(
        f"{args.out}: the camera at ({position}) m in the table frame, from {found.corners} "
        f"corners (reprojection {found.reprojection:.2f} px"
        + (
            f", the board's plane from {found.depth_points} depth points)"
            if found.depth_points
            else ")"
        )
    )
    if truth is not None:
        error_mm = float(((found.position - truth[:3, 3]) ** 2).sum() ** 0.5) * 1000
        turn = found.rotation.T @ truth[:3, :3]
        degrees = math.degrees(math.acos(max(-1.0, min(1.0, (float(turn.trace()) - 1) / 2))))
        print(f"  against the virtual Kinect's true pose: {error_mm:.1f} mm, {degrees:.2f} degrees")
    return 0


def _board_pose(x: float, y: float, yaw: float, tilt: float) -> Any:
    from cobench.sim.calibration_board import board_pose

    return board_pose(x, y, yaw, tilt)


def _images(args: argparse.Namespace, spec: Any, pose: Any) -> tuple[Any, Any, Any, Any]:
    """Colour, depth (or None), intrinsics and, in simulation, the camera's true pose."""
    import numpy as np

    from cobench.perception.calibration import board_image
    from cobench.scene.camera import CameraIntrinsics

    if args.sim:
        from cobench.sim.calibration_board import render_with_board

        rgb, depth, truth, k = render_with_board(board_image(spec, 2000.0), spec.size, pose)
        return rgb, depth, k, truth
    if args.intrinsics is None:
        raise ValueError("--image needs --intrinsics FX,FY,CX,CY (the camera's, in pixels)")
    fx, fy, cx, cy = _numbers(args.intrinsics, "--intrinsics", (4,))
    image = _read_png(args.image)
    measured: Any = None
    if args.depth is not None:
        measured = np.load(args.depth)
        if measured.shape != image.shape[:2]:
            raise ValueError(f"--depth is {measured.shape}, the image {image.shape[:2]}")
    intrinsics = CameraIntrinsics(image.shape[1], image.shape[0], fx, fy, cx, cy)
    return image, measured, intrinsics, None


def _read_png(path: Path) -> Any:
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f"cannot read an image from {path}")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def _write_png(path: Path, image: Any) -> None:
    import cv2

    if not cv2.imwrite(str(path), image):
        raise OSError(f"cannot write {path}")
