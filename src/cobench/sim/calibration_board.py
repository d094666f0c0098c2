"""A printed calibration board in the simulated workbench, at a known pose, for the virtual
Kinect to see (``cobench calibrate camera --sim`` and its tests).

The board is a thin textured plane carrying the board's image. Its pose is given as the
board frame's (see ``cobench.perception.calibration``: origin at the first square's outer
corner, x along the squares, y down the columns, z into the board) in the table frame.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

LIFT = 0.0005
"""Metres the board's face floats above the surface it lies on (no z-fighting)."""


def add_board(
    spec: Any, image: NDArray[np.uint8], size: tuple[float, float], table_from_board: FloatArray
) -> None:
    """Add the board (grey ``image``, ``size`` metres wide and high) to ``spec`` (a
    ``mujoco.MjSpec``) with its board frame at ``table_from_board`` (4 x 4)."""
    from scipy.spatial.transform import Rotation  # type: ignore[import-untyped]

    from cobench.sim._mujoco import mujoco

    mj = mujoco()
    height, width = image.shape[:2]
    texture = spec.add_texture(
        name="calibration_board", type=mj.mjtTexture.mjTEXTURE_2D, width=width, height=height
    )
    texture.nchannel = 3
    texture.data = np.repeat(image[:, :, None], 3, axis=2).tobytes()
    material = spec.add_material(name="calibration_board")
    material.textures[mj.mjtTextureRole.mjTEXROLE_RGB] = "calibration_board"
    material.texrepeat = [1, 1]
    material.texuniform = False
    # The plane's own frame: centred, z out of the printed face. The board frame has its
    # origin at the image's top left, x along the image's columns, y down its rows, z into
    # the face: plane = board · T(w/2, h/2, 0) · diag(1, -1, -1).
    w, h = size
    board_from_plane = np.eye(4)
    board_from_plane[:3, :3] = np.diag([1.0, -1.0, -1.0])
    board_from_plane[:3, 3] = [w / 2, h / 2, -LIFT]
    table_from_plane = np.asarray(table_from_board, dtype=np.float64) @ board_from_plane
    x, y, z, qw = Rotation.from_matrix(table_from_plane[:3, :3]).as_quat()
    body = spec.worldbody.add_body(
        name="calibration_board", pos=list(table_from_plane[:3, 3]), quat=[qw, x, y, z]
    )
    body.add_geom(
        name="calibration_board",
        type=mj.mjtGeom.mjGEOM_PLANE,
        size=[w / 2, h / 2, 0.001],
        material="calibration_board",
        contype=0,
        conaffinity=0,
    )


def board_pose(
    x: float, y: float, yaw: float = 0.0, tilt: float = 0.0, z: float = 0.0
) -> FloatArray:
    """The board frame of a board face up on the table with its first corner at ``(x, y,
    z)``, turned ``yaw`` about the vertical and tilted ``tilt`` about its own x axis
    (radians; positive lifts its far edge)."""
    from scipy.spatial.transform import Rotation

    face_up = np.diag([1.0, -1.0, -1.0])  # board z into the face: down into the table
    turn = Rotation.from_euler("z", yaw).as_matrix()
    lean = Rotation.from_euler("x", -tilt).as_matrix()
    transform = np.eye(4)
    transform[:3, :3] = turn @ face_up @ lean
    transform[:3, 3] = [x, y, z]
    return transform


def render_with_board(
    image: NDArray[np.uint8],
    size: tuple[float, float],
    table_from_board: FloatArray,
    *,
    seed: int = 0,
    noise: float = 1.0,
) -> tuple[NDArray[np.uint8], NDArray[np.float32], FloatArray, Any]:
    """The virtual Kinect's colour and depth images of the workbench with the board in it
    (the hand out of view), the camera's true pose in the table frame (OpenCV axes: x
    right, y down, z forward) and its ``CameraIntrinsics``. The depth has the Kinect's
    axial noise (``noise`` times its sigma, seeded) and range: 0 where nothing is measured."""
    from cobench.scene import layout
    from cobench.sim._mujoco import mujoco
    from cobench.sim.camera import CameraIntrinsics, RgbdCamera
    from cobench.sim.world import build_spec

    mj = mujoco()
    spec = build_spec()
    add_board(spec, image, size, table_from_board)
    model = spec.compile()
    data = mj.MjData(model)
    data.mocap_pos[:] = [0.0, 0.0, -2.0]  # the hand under the floor: out of the camera's view
    mj.mj_forward(model, data)
    camera = RgbdCamera(model, data, "kinect", np.random.default_rng(seed), noise=noise)
    try:
        rgb, exact = camera.render_rgbd()
    finally:
        camera.close()
    rng = np.random.default_rng([seed, 7])
    sigma = np.asarray(layout.kinect_depth_sigma(exact), dtype=np.float32)
    depth = exact + np.float32(noise) * sigma * rng.standard_normal(exact.shape, dtype=np.float32)
    near, far = layout.KINECT_RANGE
    depth[(exact < near) | (exact > far)] = 0.0
    index = model.camera("kinect").id
    truth = np.eye(4)
    truth[:3, :3] = data.cam_xmat[index].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
    truth[:3, 3] = data.cam_xpos[index]
    width, height = layout.KINECT_RESOLUTION
    intrinsics = CameraIntrinsics.from_fovy(width, height, layout.KINECT_FOVY_DEG)
    return rgb, depth, truth, intrinsics
