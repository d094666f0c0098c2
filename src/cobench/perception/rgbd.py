"""Depth and colour images to a world-frame point cloud: the step every live RGB-D camera
source shares (``cobench.perception.realsense``, ``cobench.perception.kinect``).

A depth image holds the distance along the optical axis of each pixel (uint16 in units of
``depth_scale`` metres, 1 mm by default, or float metres); 0 or NaN means no reading. Each
reading is back-projected through the pinhole model of the depth camera (OpenCV's axes: x
right, y down, z forward), coloured from the colour image and moved into the world frame by
the camera's calibration (``camera_to_world``, e.g. ``CameraPose.table_from_camera``).

When the colour camera is not the depth camera (a RealSense's two sensors), each point is
projected into the colour image (``colour_intrinsics``, ``depth_to_colour``) and takes the
colour of the pixel it lands on; points that land outside the colour image have no colour
and are dropped. Lens distortion is not modelled (a RealSense's depth stream has none; a
Kinect's lenses have a little, ignored).

One pass over the frame in a numba kernel (cached on disk): about 1.5 ms for 640x480 with
registered colour, 3 ms through a second camera, on this project's 2-core dev machine.
(The simulated Kinect has its own kernel: it starts from OpenGL's depth buffer and adds the
Kinect's noise.)
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.perception.cloud import PointCloud, check_transform
from cobench.scene.camera import CameraIntrinsics

MM = 0.001
"""Metres per unit of a uint16 depth image in millimetres (the Kinect's, a RealSense's)."""


def _check_size(image: NDArray[Any], intrinsics: CameraIntrinsics, what: str) -> None:
    expected = (intrinsics.height, intrinsics.width)
    if image.ndim < 2 or image.shape[:2] != expected:
        given = f"{image.shape[1]}x{image.shape[0]}" if image.ndim >= 2 else str(image.shape)
        raise ValueError(
            f"the {what} image is {given} pixels, expected {intrinsics.width}x"
            f"{intrinsics.height} (the camera's intrinsics)"
        )


def depth_metres(depth: NDArray[Any], depth_scale: float = MM) -> NDArray[np.float32]:
    """A depth image in metres (float32): integers times ``depth_scale``, floats as they are.
    The kernel takes anything but a positive finite number as no reading."""
    if np.issubdtype(depth.dtype, np.integer):
        return depth.astype(np.float32) * np.float32(depth_scale)
    if np.issubdtype(depth.dtype, np.floating):
        return np.ascontiguousarray(depth, dtype=np.float32)
    raise ValueError(f"a depth image must hold integers or floats, got {depth.dtype}")


def rgbd_to_cloud(
    depth: NDArray[Any],
    intrinsics: CameraIntrinsics,
    camera_to_world: ArrayLike | None,
    colour: NDArray[np.uint8] | None = None,
    *,
    t: float,
    frame: str = "camera",
    depth_scale: float = MM,
    colour_intrinsics: CameraIntrinsics | None = None,
    depth_to_colour: ArrayLike | None = None,
) -> PointCloud:
    """The world-frame cloud of one depth image (and its colour image).

    Args:
        depth: (H, W) depth along the optical axis, uint16 in ``depth_scale`` metres or float
            metres; its size must be the intrinsics' (``ValueError`` naming both sizes).
        intrinsics: the depth camera's pinhole intrinsics.
        camera_to_world: 4x4 transform from the depth camera (OpenCV axes) to the world;
            None: the points stay in the camera's frame.
        colour: (H', W', 3) uint8 RGB; None: every point is black.
        t: the capture time (s).
        frame: the cloud's camera name.
        depth_scale: metres per unit of an integer depth image.
        colour_intrinsics, depth_to_colour: the colour camera's intrinsics and the 4x4
            transform from the depth camera's frame to the colour camera's, when the colour
            image is not registered to the depth image (both None: it is, pixel for pixel).
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"a depth image must be (H, W), got shape {depth.shape}")
    _check_size(depth, intrinsics, "depth")
    world = check_transform(camera_to_world)
    registered = colour_intrinsics is None and depth_to_colour is None
    lens = intrinsics if colour_intrinsics is None else colour_intrinsics
    to_colour = check_transform(depth_to_colour, "depth_to_colour")
    if colour is None:
        image = np.zeros((intrinsics.height, intrinsics.width, 3), dtype=np.uint8)
        lens, registered = intrinsics, True
    else:
        image = np.asarray(colour)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(
                f"a colour image must be (H, W, 3) uint8 RGB, got shape {image.shape} "
                f"of {image.dtype}"
            )
        _check_size(image, lens, "colour")
    xyz = np.empty((depth.size, 3), dtype=np.float32)
    rgb = np.empty((depth.size, 3), dtype=np.uint8)
    count = _backproject(
        depth_metres(depth, depth_scale),
        np.ascontiguousarray(image),
        np.array([intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy]),
        np.array([lens.fx, lens.fy, lens.cx, lens.cy]),
        registered,
        to_colour,
        world,
        xyz,
        rgb,
    )
    return PointCloud(xyz[:count], rgb[:count], float(t), frame)


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _backproject(
    depth: Any,
    colour: Any,
    lens: Any,
    colour_lens: Any,
    registered: bool,
    to_colour: Any,
    world: Any,
    xyz_out: Any,
    rgb_out: Any,
) -> int:
    """One pass over the depth image: each reading back-projected, coloured (its own pixel,
    or where it lands in the colour image: nothing there, no point) and moved into the
    world; the number of points written."""
    height, width = depth.shape
    colour_height, colour_width = colour.shape[0], colour.shape[1]
    fx, fy, cx, cy = lens[0], lens[1], lens[2], lens[3]
    n = 0
    for row in range(height):
        for col in range(width):
            z = depth[row, col]
            if not (z > 0.0 and z < np.inf):
                continue
            x = (col - cx) / fx * z
            y = (row - cy) / fy * z
            if registered:
                crow, ccol = row, col
            else:
                sx = to_colour[0, 0] * x + to_colour[0, 1] * y + to_colour[0, 2] * z
                sy = to_colour[1, 0] * x + to_colour[1, 1] * y + to_colour[1, 2] * z
                sz = to_colour[2, 0] * x + to_colour[2, 1] * y + to_colour[2, 2] * z
                sx += to_colour[0, 3]
                sy += to_colour[1, 3]
                sz += to_colour[2, 3]
                if sz <= 0.0:
                    continue
                ccol = int(np.rint(sx / sz * colour_lens[0] + colour_lens[2]))
                crow = int(np.rint(sy / sz * colour_lens[1] + colour_lens[3]))
                if ccol < 0 or ccol >= colour_width or crow < 0 or crow >= colour_height:
                    continue
            for a in range(3):
                xyz_out[n, a] = world[a, 0] * x + world[a, 1] * y + world[a, 2] * z + world[a, 3]
                rgb_out[n, a] = colour[crow, ccol, a]
            n += 1
    return n
