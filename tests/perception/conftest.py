"""Frames of the simulated Kinect for the live camera sources' tests: what a real camera
would send (colour and metric depth images, the intrinsics and the camera's pose) and the
cloud the simulator makes of the same frame, to compare a source's cloud with."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest
from numpy.typing import NDArray

from cobench.scene import layout
from cobench.scene.camera import CameraIntrinsics
from cobench.sim.camera import PointCloud
from cobench.sim.workbench import Workbench

HANDS = ((0.1, -0.1, 0.1), (-0.2, 0.05, 0.15), (0.3, -0.2, 0.08))
"""Where the glove is in the three frames."""


@dataclass(frozen=True)
class SimFrame:
    """One frame: ``rgb`` (H, W, 3), ``depth`` (H, W) float32 m along the optical axis (0
    outside the Kinect's range), the ``intrinsics``, the camera's pose ``camera_to_world``
    (OpenCV axes), the simulator's own ``cloud`` of it (exact depth), the glove at ``hand``."""

    t: float
    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    intrinsics: CameraIntrinsics
    camera_to_world: NDArray[np.float64]
    cloud: PointCloud
    hand: NDArray[np.float64]

    def camera_frame(self, xyz: NDArray[np.float32]) -> NDArray[np.float64]:
        """World points back in the camera's frame."""
        rotation, origin = self.camera_to_world[:3, :3], self.camera_to_world[:3, 3]
        return np.asarray((xyz.astype(np.float64) - origin) @ rotation, dtype=np.float64)


@pytest.fixture(scope="session")
def sim_frames() -> Iterator[list[SimFrame]]:
    """Three frames of the noise-free simulated Kinect, the glove at :data:`HANDS`."""
    bench = Workbench(seed=0, camera_noise=0.0)
    try:
        camera = bench.camera()
        frames = []
        for hand in HANDS:
            bench.set_hand(hand)
            bench.step(0.05)
            rgb, depth = camera.render_rgbd()
            near, far = layout.KINECT_RANGE
            depth[(depth <= near) | (depth >= far)] = 0.0
            pose = np.eye(4)
            pose[:3, :3] = bench.data.cam_xmat[camera.camera_id].reshape(3, 3) @ np.diag(
                [1.0, -1.0, -1.0]
            )
            pose[:3, 3] = bench.data.cam_xpos[camera.camera_id]
            cloud = camera.capture()
            frames.append(
                SimFrame(cloud.t, rgb, depth, camera.intrinsics, pose, cloud, bench.hand_position())
            )
        yield frames
    finally:
        bench.close()
