"""The virtual Kinect: offscreen RGB-D rendering turned into a world-frame point cloud.

Depth comes from MuJoCo's depth buffer (distance along the optical axis), with the Kinect's
range limits and its depth-dependent axial noise (seeded), then back-projected through the
pinhole model of the camera and moved into the world frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobench.scene import layout
from cobench.scene.camera import CameraIntrinsics

__all__ = ["CameraIntrinsics", "PointCloud", "RgbdCamera"]


@dataclass(frozen=True, slots=True)
class PointCloud:
    """A registered point cloud: ``xyz`` (N, 3) float32 in the world frame (m), ``rgb`` (N, 3)
    uint8, captured at sim time ``t`` (s) by camera ``frame``."""

    xyz: NDArray[np.float32]
    rgb: NDArray[np.uint8]
    t: float
    frame: str = "kinect"

    def __len__(self) -> int:
        return int(self.xyz.shape[0])


class RgbdCamera:
    """Renders one MuJoCo camera offscreen and converts frames to point clouds.

    Colour and depth come from a single render pass (``mjr_readPixels`` reads both buffers).

    Args:
        model, data: the MuJoCo model and data (its state is read, never changed; derived
            positions are brought up to date before each render).
        name: the camera's name in the model.
        rng: source of the depth noise.
        noise: scale of the Kinect noise model (0 for exact depth).
    """

    def __init__(
        self,
        model: Any,
        data: Any,
        name: str,
        rng: np.random.Generator,
        noise: float = 1.0,
    ) -> None:
        from cobench.sim._mujoco import mujoco

        self._mujoco = mujoco()
        self.model = model
        self.data = data
        self.name = name
        self.rng = rng
        self.noise = noise
        mj = self._mujoco
        self.camera_id = int(mj.mj_name2id(model, mj.mjtObj.mjOBJ_CAMERA, name))
        if self.camera_id < 0:
            raise KeyError(f"no camera {name!r} in the model")
        width, height = layout.KINECT_RESOLUTION
        fovy = float(model.cam_fovy[self.camera_id])
        self.intrinsics = CameraIntrinsics.from_fovy(width, height, fovy)
        extent = float(model.stat.extent)
        self._planes = (float(model.vis.map.znear) * extent, float(model.vis.map.zfar) * extent)
        self._gl: Any = None
        self._rgb = np.empty((height, width, 3), dtype=np.uint8)
        self._zbuffer = np.empty((height, width), dtype=np.float32)

    def _context(self) -> Any:
        """GL context, MuJoCo render context, scene and camera, made on first use."""
        if self._gl is None:
            mj = self._mujoco
            width, height = layout.KINECT_RESOLUTION
            try:
                gl = mj.GLContext(width, height)
                gl.make_current()
                context = mj.MjrContext(self.model, mj.mjtFontScale.mjFONTSCALE_150)
            except Exception as error:
                raise RuntimeError(
                    "offscreen rendering is unavailable: install EGL or OSMesa "
                    "(bash scripts/system-deps.sh as root) or set MUJOCO_GL=osmesa; "
                    f"MuJoCo said: {error}"
                ) from error
            mj.mjr_setBuffer(mj.mjtFramebuffer.mjFB_OFFSCREEN, context)
            camera = mj.MjvCamera()
            camera.type = mj.mjtCamera.mjCAMERA_FIXED
            camera.fixedcamid = self.camera_id
            scene = mj.MjvScene(self.model, maxgeom=2000)
            viewport = mj.MjrRect(0, 0, width, height)
            self._gl = (gl, context, scene, camera, mj.MjvOption(), viewport)
        return self._gl

    def _render(self) -> None:
        mj = self._mujoco
        gl, context, scene, camera, option, viewport = self._context()
        gl.make_current()
        # Show the world as it is now (a hand moved since the last step included): derived
        # positions only, the simulation's state is untouched.
        mj.mj_kinematics(self.model, self.data)
        mj.mj_camlight(self.model, self.data)
        mj.mjv_updateScene(
            self.model, self.data, option, None, camera, mj.mjtCatBit.mjCAT_ALL, scene
        )
        mj.mjr_render(viewport, scene, context)
        mj.mjr_readPixels(self._rgb, self._zbuffer, viewport, context)

    def render_rgbd(self) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
        """The colour image (H, W, 3) and metric depth along the optical axis (H, W), both
        noise-free, row 0 at the top."""
        self._render()
        near, far = self._planes
        depth = near / (1.0 - self._zbuffer[::-1] * (1.0 - near / far))
        return self._rgb[::-1].copy(), depth.astype(np.float32)

    def capture(self) -> PointCloud:
        """One frame as a world-frame point cloud with Kinect-like depth noise and range."""
        from cobench.sim._cloud import depth_to_cloud

        self._render()
        height, width = self._zbuffer.shape
        if self.noise > 0:
            noise = self.rng.standard_normal((height, width), dtype=np.float32) * np.float32(
                self.noise
            )
        else:
            noise = np.zeros((height, width), dtype=np.float32)
        xyz = np.empty((height * width, 3), dtype=np.float32)
        rgb = np.empty((height * width, 3), dtype=np.uint8)
        depth = np.empty((height, width), dtype=np.float32)
        k = self.intrinsics
        count = depth_to_cloud(
            self._zbuffer,
            self._rgb,
            noise,
            *self._planes,
            *layout.KINECT_RANGE,
            k.fx,
            k.fy,
            k.cx,
            k.cy,
            np.asarray(self.data.cam_xmat[self.camera_id], dtype=np.float64).reshape(3, 3),
            np.asarray(self.data.cam_xpos[self.camera_id], dtype=np.float64),
            xyz,
            rgb,
            depth,
        )
        return PointCloud(
            xyz=xyz[:count], rgb=rgb[:count], t=float(self.data.time), frame=self.name
        )

    def close(self) -> None:
        """Free the GL context."""
        if self._gl is not None:
            gl, context, *_ = self._gl
            context.free()
            gl.free()
            self._gl = None
