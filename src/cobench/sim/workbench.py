"""The simulated collaborative workbench (paper §III-A): two youBot arms, three blocks, the
human's hand and an overhead RGB-D camera, in MuJoCo.

``Workbench(seed)`` is deterministic: the same seed and the same commands give bit-identical
trajectories. Time advances only through ``step(dt)``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.scene import layout
from cobench.scene.predicates import WorldState
from cobench.sim._mujoco import mujoco as _mujoco
from cobench.sim.arm import SimArmController
from cobench.sim.camera import RgbdCamera
from cobench.sim.world import build_model, weld_name

FloatArray = NDArray[np.float64]


class Workbench:
    """The MuJoCo workbench.

    Args:
        seed: seeds the camera noise and any jitter; ``reset(seed)`` reseeds.
        camera_noise: scale of the Kinect depth noise (0 for exact depth).
        weld_assist: hold a block with a weld once a closing gripper touches it with both
            fingers (and the hand's carried block always), so grasps do not slip at a coarse
            physics step. Off, grasps rely on contact friction alone.
    """

    def __init__(self, seed: int = 0, camera_noise: float = 1.0, weld_assist: bool = True):
        self.mujoco = _mujoco()
        mujoco = self.mujoco
        self.model = build_model()
        self.data = mujoco.MjData(self.model)
        self.camera_noise = camera_noise
        self.weld_assist = weld_assist
        self._rng = np.random.default_rng(seed)
        self._hand_mocap = int(
            self.model.body_mocapid[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "hand")]
        )
        self._block_body = {
            name: int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name))
            for name in layout.BLOCK_NAMES
        }
        self._block_qpos = {
            name: int(
                self.model.jnt_qposadr[
                    mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, f"{name}_free")
                ]
            )
            for name in layout.BLOCK_NAMES
        }
        self._eq_data0 = self.model.eq_data.copy()
        self._finger_bodies = {
            arm: tuple(
                int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"{arm}_finger_{side}"))
                for side in ("l", "r")
            )
            for arm in layout.ARM_NAMES
        }
        self._arms = {name: SimArmController(self, name) for name in layout.ARM_NAMES}
        self._arm_list = tuple(self._arms.values())
        self._cameras: dict[str, RgbdCamera] = {}
        self._held: dict[str, str] = {}
        self.reset(seed)

    # -- time ---------------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulation time (s)."""
        return float(self.data.time)

    def step(self, dt: float = layout.TIMESTEP) -> None:
        """Advance the simulation by ``dt`` s (a whole number of physics steps, at least one)."""
        if not _positive_seconds(dt):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        model, data, mujoco = self.model, self.data, self.mujoco
        steps = max(1, round(dt / model.opt.timestep))
        arms = self._arm_list
        mj_step = mujoco.mj_step
        # Weld assist acts only on an arm that holds a block or closes its gripper, and
        # nothing in these steps but weld assist changes what the arms hold or command:
        # with no such arm now, it would do nothing at any of them.
        watch_grasps = self.weld_assist and self._grasps_to_watch()
        for _ in range(steps):
            t = float(data.time)
            for arm in arms:
                arm.apply_control(t)
            mj_step(model, data)
            if watch_grasps:
                self._update_grasps()
        # mj_step leaves positions (xpos, site_xpos, cameras) as they were before its last
        # integration: bring them up to the new state, so every reader sees the present.
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)

    def reset(self, seed: int | None = None) -> None:
        """Blocks, arms and hand back to the start; reseeds the noise if ``seed`` is given."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            for camera in self._cameras.values():
                camera.rng = self._rng
        self.mujoco.mj_resetData(self.model, self.data)
        self.model.eq_data[:] = self._eq_data0
        self.data.eq_active[:] = 0
        self._held.clear()
        for spec in layout.BLOCKS:
            address = self._block_qpos[spec.name]
            self.data.qpos[address : address + 7] = [
                spec.position[0],
                spec.position[1],
                spec.half_size[2],
                1.0,
                0.0,
                0.0,
                0.0,
            ]
        self.data.mocap_pos[self._hand_mocap] = layout.HAND_START
        for arm in self._arms.values():
            arm.reset(np.asarray(layout.REST_POSE, dtype=np.float64))
        self.mujoco.mj_forward(self.model, self.data)

    # -- parts ----------------------------------------------------------------------------

    def arm(self, name: str) -> SimArmController:
        """The controller of ``left_arm`` or ``right_arm``."""
        if name not in self._arms:
            raise KeyError(f"no arm {name!r}; the arms are {layout.ARM_NAMES}")
        return self._arms[name]

    def camera(self, name: str = "kinect") -> RgbdCamera:
        """The RGB-D camera ``name`` (created on first use)."""
        if name not in self._cameras:
            self._cameras[name] = RgbdCamera(
                self.model, self.data, name, self._rng, self.camera_noise
            )
        return self._cameras[name]

    def set_hand(self, position: ArrayLike) -> None:
        """Move the human's hand (a mocap body) to ``position`` (world, m)."""
        p = np.asarray(position, dtype=np.float64)
        values = p.tolist() if p.shape == (3,) else []
        if not (values and all(map(math.isfinite, values))):
            raise ValueError(f"hand position must be a finite (x, y, z), got {position!r}")
        problem = layout.within_hand_bounds(tuple(values))
        if problem is not None:
            raise ValueError(f"hand position {p.tolist()} is outside the workspace: {problem}")
        self.data.mocap_pos[self._hand_mocap] = p

    def hand_position(self) -> FloatArray:
        """Where the hand is (world, m)."""
        return np.array(self.data.mocap_pos[self._hand_mocap])

    def block_position(self, name: str) -> FloatArray:
        """Centre of a block (world, m)."""
        return np.array(self.data.xpos[self._body(name)])

    def block_quat(self, name: str) -> FloatArray:
        """Orientation of a block (w, x, y, z)."""
        return np.array(self.data.xquat[self._body(name)])

    def move_block(self, name: str, xy: ArrayLike) -> None:
        """Put block ``name`` at rest, upright, with its centre over ``xy`` (table-plane x, y
        in m) on the table top, as between trials. Nothing checks that it does not overlap
        another block or an arm; a held block is refused."""
        self._body(name)
        p = np.asarray(xy, dtype=np.float64)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise ValueError(f"block position must be a finite (x, y), got {xy!r}")
        half = layout.block(name).half_size
        for k in range(2):
            limit = layout.TABLE_SIZE[k] / 2 - half[k]
            if not -limit <= p[k] <= limit:
                raise ValueError(
                    f"{name} at {p.tolist()} would not be on the table: {'xy'[k]} must be in "
                    f"[{-limit:.3f}, {limit:.3f}] m"
                )
        if name in self._held.values():
            raise ValueError(f"{name} is held; release it before moving it")
        address = self._block_qpos[name]
        self.data.qpos[address : address + 7] = [p[0], p[1], half[2], 1.0, 0.0, 0.0, 0.0]
        dof = int(self.model.jnt_dofadr[self.model.body_jntadr[self._block_body[name]]])
        self.data.qvel[dof : dof + 6] = 0.0
        self.mujoco.mj_forward(self.model, self.data)

    def _body(self, name: str) -> int:
        if name not in self._block_body:
            raise KeyError(f"no block {name!r}; the blocks are {layout.BLOCK_NAMES}")
        return self._block_body[name]

    def state(self) -> WorldState:
        """A snapshot for the world predicates."""
        return WorldState(
            t=self.time,
            blocks={n: self.block_position(n) for n in layout.BLOCK_NAMES},
            block_quats={n: self.block_quat(n) for n in layout.BLOCK_NAMES},
            end_effectors={n: a.end_effector_position() for n, a in self._arms.items()},
            hand=self.hand_position(),
        )

    # -- holding ------------------------------------------------------------------------

    def held(self) -> dict[str, str]:
        """What each holder (an arm's name, or ``"hand"``) holds by weld: holder → block."""
        return dict(self._held)

    def grasp(self, holder: str, block: str) -> None:
        """Weld ``block`` to ``holder`` (``"hand"`` or an arm) in their current relative pose.

        The human's hand carries blocks this way; arms do it automatically when weld assist
        is on and a closing gripper touches a block with both fingers.
        """
        if holder in self._held:
            raise ValueError(f"{holder} already holds {self._held[holder]}; release it first")
        if block in self._held.values():
            raise ValueError(f"{block} is already held")
        self._body(block)
        body, eq = self._weld(holder, block)
        self._set_relative_pose(eq, body, block)
        self.data.eq_active[eq] = 1
        self._held[holder] = block

    def release(self, holder: str) -> None:
        """Let go of whatever ``holder`` holds (no-op if nothing)."""
        block = self._held.pop(holder, None)
        if block is None:
            return
        self.data.eq_active[self._weld(holder, block)[1]] = 0

    def _weld(self, holder: str, block: str) -> tuple[str, int]:
        """The body that holds for ``holder`` and the id of its weld to ``block``."""
        body = "hand" if holder == "hand" else f"{self.arm(holder).name}_link_5"
        eq = self.mujoco.mj_name2id(
            self.model, self.mujoco.mjtObj.mjOBJ_EQUALITY, weld_name(body, block)
        )
        return body, int(eq)

    def _set_relative_pose(self, eq: int, holder: str, block: str) -> None:
        mujoco = self.mujoco
        h = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, holder)
        b = self._body(block)
        rot_h = self.data.xmat[h].reshape(3, 3)
        rel_pos = rot_h.T @ (self.data.xpos[b] - self.data.xpos[h])
        inv = np.zeros(4)
        mujoco.mju_negQuat(inv, self.data.xquat[h])
        rel_quat = np.zeros(4)
        mujoco.mju_mulQuat(rel_quat, inv, self.data.xquat[b])
        # eq_data for a weld: anchor (3), relative pose of body2 in body1: pos (3), quat (4).
        self.model.eq_data[eq, 0:3] = 0.0
        self.model.eq_data[eq, 3:6] = rel_pos
        self.model.eq_data[eq, 6:10] = rel_quat
        self.model.eq_data[eq, 10] = 1.0

    def _grasps_to_watch(self) -> bool:
        """Whether weld assist has anything to watch: an arm holding a block (it may open)
        or closing its gripper (it may touch one)."""
        held = self._held
        for name, arm in self._arms.items():
            if name in held or not arm.command.gripper_target >= arm.arm.finger_max - 1e-4:
                return True
        return False

    def _update_grasps(self) -> None:
        """Weld assist: hold a block a closing gripper touches with both fingers; let go when
        the gripper opens."""
        held = self._held
        for name, arm in self._arms.items():
            target = arm.command.gripper_target
            if name in held:
                if target > arm.gripper() + 0.002:  # opening: let go
                    self.release(name)
                continue
            if target >= arm.arm.finger_max - 1e-4:  # not asked to close
                continue
            block = self._touched_by_both_fingers(name)
            if block is not None:
                self.grasp(name, block)

    def _touched_by_both_fingers(self, arm: str) -> str | None:
        """The first block (in ``layout.BLOCK_NAMES`` order) that no one holds and that is in
        contact with both fingers of ``arm``, if any."""
        ncon = int(self.data.ncon)
        if ncon == 0:
            return None
        pairs = self.model.geom_bodyid[self.data.contact.geom[:ncon]].tolist()  # body pairs
        left, right = self._finger_bodies[arm]
        touching: dict[int, set[int]] = {left: set(), right: set()}  # finger → bodies
        for a, b in pairs:
            if a in touching:
                touching[a].add(b)
            if b in touching:
                touching[b].add(a)
        if not (touching[left] and touching[right]):
            return None
        held = set(self._held.values())
        for block, body in self._block_body.items():
            if block in held:  # another holder has it: no weld tug-of-war
                continue
            if body in touching[left] and body in touching[right]:
                return block
        return None

    def close(self) -> None:
        """Free rendering contexts."""
        for camera in self._cameras.values():
            camera.close()
        self._cameras.clear()


def _positive_seconds(dt: float) -> bool:
    """Whether ``dt`` is a finite number above 0 (``numpy.isfinite`` takes numpy's numbers
    too; for a plain float ``math.isfinite`` gives its answer faster)."""
    if type(dt) is float:
        return math.isfinite(dt) and dt > 0
    return bool(np.isfinite(dt) and dt > 0)
