"""Camera-to-table calibration from a printed ChArUco board laid at a known place on the table.

The camera sees the board; OpenCV's aruco module finds its chessboard corners (the markers
name them), and the board's pose in the camera follows from them (``solvePnP``). A board
lying flat and seen from above is nearly fronto-parallel, where the corners alone fix its
tilt poorly (a degree or two at the Kinect's resolution); with the depth image, the board's
plane is fitted to the depth points inside its corners and the tilt and distance are taken
from that plane, the in-plane position and yaw from the corners. Knowing where the board
lies on the table gives the camera's pose in the table frame:

    table_from_camera = table_from_board · inverse(camera_from_board)

Frames. The board's frame is OpenCV's: its origin at the outer corner of the first square
(the top left of :func:`board_image`), x along the rows' squares, y down the columns, z
into the board (a board lying face up has z pointing down into the table). The camera's
frame is OpenCV's: x right, y down, z along the optical axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobench.scene.camera import CameraIntrinsics

FloatArray = NDArray[np.float64]

MIN_CORNERS = 8
"""Fewer chessboard corners found than this: the board is not seen well enough."""

MAX_OBLIQUITY_DEG = 50.0
"""A board whose normal is further than this from the optical axis is too oblique: beyond it
the corners are found only in part (at 55 degrees, 15 of 40 on the virtual Kinect) and a
real camera's depth degrades at grazing angles."""


class CalibrationError(ValueError):
    """The image does not give the camera's pose (the board is not seen, or too oblique)."""


@dataclass(frozen=True, slots=True)
class BoardSpec:
    """A ChArUco board: ``squares`` (columns, rows) of ``square`` metres, markers of
    ``marker`` metres, from OpenCV's ``dictionary`` (a ``cv2.aruco.DICT_*`` name)."""

    squares: tuple[int, int] = (9, 6)
    square: float = 0.06
    marker: float = 0.045
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        columns, rows = self.squares
        if columns < 3 or rows < 3:
            raise ValueError(f"a board needs at least 3 x 3 squares, got {self.squares}")
        if not (0 < self.marker < self.square):
            raise ValueError(
                f"the markers ({self.marker} m) must be smaller than the squares ({self.square} m)"
            )

    @property
    def size(self) -> tuple[float, float]:
        """The board's width and height (m)."""
        return (self.squares[0] * self.square, self.squares[1] * self.square)

    def board(self) -> Any:
        """The ``cv2.aruco.CharucoBoard``."""
        cv2 = _cv2()
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(self.squares, self.square, self.marker, dictionary)


def board_image(spec: BoardSpec, pixels_per_metre: float = 4000.0) -> NDArray[np.uint8]:
    """The board to print (grey levels), at ``pixels_per_metre`` (4000: about 100 dpi)."""
    width, height = spec.size
    size = (round(width * pixels_per_metre), round(height * pixels_per_metre))
    image: NDArray[np.uint8] = spec.board().generateImage(size, marginSize=0)
    return image


@dataclass(frozen=True, slots=True)
class CameraPose:
    """The camera's pose in the table frame, and how well the board fixed it.

    Attributes:
        table_from_camera: the 4 x 4 transform (OpenCV's camera frame).
        corners: chessboard corners used.
        reprojection: RMS reprojection error of the corners (pixels).
        obliquity: angle between the board's normal and the optical axis (degrees).
        depth_points: depth points the board's plane was fitted to (0: no depth).
    """

    table_from_camera: FloatArray
    corners: int
    reprojection: float
    obliquity: float
    depth_points: int

    @property
    def position(self) -> FloatArray:
        return np.asarray(self.table_from_camera[:3, 3], dtype=np.float64)

    @property
    def rotation(self) -> FloatArray:
        return np.asarray(self.table_from_camera[:3, :3], dtype=np.float64)

    def to_yaml(self) -> str:
        """The file the camera sources read (``frame``: the table's; OpenCV camera axes)."""
        import yaml

        qx, qy, qz, qw = _quaternion_xyzw(self.rotation)
        document = {
            "frame": "table",
            "camera_axes": "opencv (x right, y down, z forward)",
            "position": [round(float(v), 6) for v in self.position],
            "orientation_xyzw": [round(float(v), 9) for v in (qx, qy, qz, qw)],
            "corners": self.corners,
            "reprojection_px": round(self.reprojection, 4),
            "obliquity_deg": round(self.obliquity, 3),
            "depth_points": self.depth_points,
        }
        return str(yaml.safe_dump(document, sort_keys=False))

    @classmethod
    def from_yaml(cls, path: Path) -> CameraPose:
        """A pose written by :meth:`to_yaml`; ``ValueError`` naming what is wrong."""
        import yaml

        try:
            document = yaml.safe_load(path.read_text())
            position = np.array(document["position"], dtype=np.float64)
            quaternion = np.array(document["orientation_xyzw"], dtype=np.float64)
        except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as error:
            raise ValueError(f"{path} is not a camera pose file: {error}") from None
        if position.shape != (3,) or quaternion.shape != (4,) or not np.isfinite(quaternion).all():
            raise ValueError(f"{path}: position must be 3 numbers and orientation_xyzw 4")
        norm = float(np.linalg.norm(quaternion))
        if not 0.99 < norm < 1.01:
            raise ValueError(f"{path}: orientation_xyzw must be a unit quaternion, norm {norm}")
        transform = np.eye(4)
        transform[:3, :3] = _rotation_xyzw(quaternion / norm)
        transform[:3, 3] = position
        return cls(transform, int(document.get("corners", 0)), 0.0, 0.0, 0)


def estimate_camera_pose(
    rgb: NDArray[np.uint8],
    intrinsics: CameraIntrinsics,
    spec: BoardSpec,
    table_from_board: FloatArray,
    depth: NDArray[np.floating[Any]] | None = None,
) -> CameraPose:
    """The camera's pose in the table frame from one image of the board (see the module
    doc); ``CalibrationError`` saying why when the board is not seen or is too oblique."""
    cv2 = _cv2()
    if rgb.ndim != 3 or rgb.shape[:2] != (intrinsics.height, intrinsics.width):
        raise CalibrationError(
            f"expected a {intrinsics.width} x {intrinsics.height} colour image, got shape "
            f"{rgb.shape}"
        )
    board = spec.board()
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(gray)
    found = 0 if ids is None else len(ids)
    wanted = (spec.squares[0] - 1) * (spec.squares[1] - 1)
    if found < MIN_CORNERS:
        raise CalibrationError(
            f"the board is not seen: {found} of its {wanted} corners found, at least "
            f"{MIN_CORNERS} needed (is it in view, lit and unoccluded?)"
        )
    objects, points = board.matchImagePoints(corners, ids)
    matrix = intrinsics.matrix()
    ok, rvec, tvec = cv2.solvePnP(objects, points, matrix, None)
    if not ok:
        raise CalibrationError("the board's corners give no pose (solvePnP failed)")
    rotation, _ = cv2.Rodrigues(rvec)
    camera_from_board = np.eye(4)
    camera_from_board[:3, :3] = rotation
    camera_from_board[:3, 3] = tvec.ravel()
    projected, _ = cv2.projectPoints(objects, rvec, tvec, matrix, None)
    residuals = projected.reshape(-1, 2) - points.reshape(-1, 2)
    reprojection = float(np.sqrt(np.mean(np.sum(residuals**2, axis=1))))
    used = 0
    if depth is not None:
        camera_from_board, used = _fit_plane(camera_from_board, points, depth, intrinsics)
    normal = camera_from_board[:3, 2]
    obliquity = math.degrees(math.acos(min(1.0, abs(float(normal[2])))))
    if obliquity > MAX_OBLIQUITY_DEG:
        raise CalibrationError(
            f"the board is too oblique: {obliquity:.0f} degrees from facing the camera, at "
            f"most {MAX_OBLIQUITY_DEG:.0f} (lay it flatter or move the camera over it)"
        )
    table_from_camera = np.asarray(table_from_board, dtype=np.float64) @ _inverse(camera_from_board)
    return CameraPose(table_from_camera, found, reprojection, obliquity, used)


def _fit_plane(
    camera_from_board: FloatArray,
    corners: NDArray[np.floating[Any]],
    depth: NDArray[np.floating[Any]],
    intrinsics: CameraIntrinsics,
) -> tuple[FloatArray, int]:
    """The board's pose with its tilt and distance from the depth points inside its corners
    (:func:`_plane_along_rays`); the corners' pose where too few depths are valid."""
    cv2 = _cv2()
    hull = cv2.convexHull(corners.reshape(-1, 2).astype(np.float32)).astype(np.int32)
    mask = np.zeros(depth.shape, dtype=np.uint8)
    cv2.fillConvexPoly(mask, hull, 1)
    mask = cv2.erode(mask, np.ones((5, 5), np.uint8))  # not the board's edge
    rows, columns = np.nonzero(mask & np.isfinite(depth) & (depth > 0))
    if rows.size < 100:
        return camera_from_board, 0
    z = depth[rows, columns].astype(np.float64)
    u = (columns - intrinsics.cx) / intrinsics.fx
    v = (rows - intrinsics.cy) / intrinsics.fy
    normal, distance = _plane_along_rays(u, v, z)
    old = camera_from_board[:3, 2]
    if float(normal @ old) < 0:
        normal, distance = -normal, -distance
    fixed = camera_from_board.copy()
    fixed[:3, :3] = _rotation_between(old, normal) @ camera_from_board[:3, :3]
    # The origin moves along its viewing ray onto the fitted plane.
    origin = camera_from_board[:3, 3]
    fixed[:3, 3] = origin * distance / float(normal @ origin)
    return fixed, int(rows.size)


def _plane_along_rays(
    u: FloatArray, v: FloatArray, z: FloatArray, rounds: int = 4
) -> tuple[FloatArray, float]:
    """The plane ``n . X = d`` of most of the depth points ``X = z (u, v, 1)``.

    A depth camera errs along its rays, so the plane is fitted where that error lives: on a
    plane, ``1/z = (n . (u, v, 1)) / d`` is linear in ``u`` and ``v``, fitted by least
    squares; then again without the points far from it (an arm or a block over the board),
    ``rounds`` times. Far: a depth residual over three robust deviations, and over 3 mm."""
    design = np.stack([u, v, np.ones_like(u)], axis=1)
    inverse = 1.0 / z
    kept = np.ones(z.shape, dtype=bool)
    coefficients = np.zeros(3)
    for _ in range(rounds):
        coefficients, *_ = np.linalg.lstsq(design[kept], inverse[kept], rcond=None)
        residual = np.abs(design @ coefficients - inverse) * z**2  # in metres of depth
        spread = 1.4826 * float(np.median(np.abs(residual[kept] - np.median(residual[kept]))))
        near = residual <= max(3.0 * spread, 0.003)
        if near.sum() < 100:
            break
        kept = near
    size = float(np.linalg.norm(coefficients))
    return coefficients / size, 1.0 / size


def _rotation_between(a: FloatArray, b: FloatArray) -> FloatArray:
    """The smallest rotation taking direction ``a`` to direction ``b``."""
    from scipy.spatial.transform import Rotation  # type: ignore[import-untyped]

    turn, _ = Rotation.align_vectors(b[None, :], a[None, :])
    return np.asarray(turn.as_matrix(), dtype=np.float64)


def _inverse(transform: FloatArray) -> FloatArray:
    inverse = np.eye(4)
    inverse[:3, :3] = transform[:3, :3].T
    inverse[:3, 3] = -transform[:3, :3].T @ transform[:3, 3]
    return inverse


def _quaternion_xyzw(rotation: FloatArray) -> tuple[float, float, float, float]:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    return float(x), float(y), float(z), float(w)


def _rotation_xyzw(quaternion: FloatArray) -> FloatArray:
    from scipy.spatial.transform import Rotation

    return np.asarray(Rotation.from_quat(quaternion).as_matrix(), dtype=np.float64)


def _cv2() -> Any:
    try:
        import cv2
    except ImportError:  # pragma: no cover - a declared dependency
        raise ImportError(
            "calibration needs OpenCV: pip install 'opencv-python-headless>=4.8'"
        ) from None
    return cv2
