"""Builds the workbench's MuJoCo model with ``MjSpec``: table, arms, blocks, hand, Kinect.

Everything placed here comes from ``cobench.scene.layout``; the arms come from
``cobench.sim.mjcf.add_arm``, the same description the kinematics and IK use.

Grasping is by contact and friction. Because a 5 cm-scale physics grasp is fragile at a 2 ms
step, each (gripper, block) and (hand, block) pair also has a weld constraint, off by default,
that the simulator switches on while a block is held (the "weld assist", documented in
``Workbench.grasp``).
"""

from __future__ import annotations

import math
from typing import Any

from cobench.scene import layout
from cobench.sim._mujoco import mujoco as _mujoco


def _quat_z(angle: float) -> list[float]:
    return [math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)]


def build_spec() -> Any:
    """The workbench as an ``mujoco.MjSpec`` (not compiled)."""
    mujoco = _mujoco()
    from cobench.sim.mjcf import add_arm, set_recommended_options

    spec = mujoco.MjSpec()
    spec.modelname = "cobench_workbench"
    set_recommended_options(spec)  # the options the arms are tuned for (elliptic cone, ...)
    spec.option.timestep = layout.TIMESTEP
    spec.visual.global_.offwidth = layout.KINECT_RESOLUTION[0]
    spec.visual.global_.offheight = layout.KINECT_RESOLUTION[1]
    world = spec.worldbody

    # Even, shadowless light: like a lab's ceiling panels, and cheap to render on the CPU.
    light = world.add_light(name="ceiling", pos=[0, 0, 2.5], dir=[0, 0, -1])
    light.diffuse = [0.55, 0.55, 0.55]
    light.specular = [0.05, 0.05, 0.05]
    light.ambient = [0.35, 0.35, 0.35]
    light.castshadow = False
    spec.visual.headlight.active = 0
    floor = world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1], pos=[0, 0, -0.75]
    )
    floor.rgba = [0.35, 0.35, 0.38, 1]
    width, depth = layout.TABLE_SIZE
    table = world.add_body(name="table", pos=[0, 0, -layout.TABLE_THICKNESS / 2])
    top = table.add_geom(
        name="table_top",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[width / 2, depth / 2, layout.TABLE_THICKNESS / 2],
        friction=[0.6, 0.005, 0.0001],
    )
    top.rgba = [0.72, 0.6, 0.45, 1]

    for name in layout.ARM_NAMES:
        x, y, z = layout.arm_base(name)
        add_arm(spec, world, name, (x, y, z), _quat_z(layout.ARM_BASE_YAW))

    for block in layout.BLOCKS:
        body = world.add_body(
            name=block.name, pos=[block.position[0], block.position[1], block.half_size[2]]
        )
        body.add_freejoint(name=f"{block.name}_free")
        geom = body.add_geom(
            name=f"{block.name}_geom",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(block.half_size),
            mass=block.mass,
            friction=[1.0, 0.01, 0.001],
            condim=4,
        )
        geom.rgba = list(block.rgba)

    _add_hand(spec, world, mujoco)
    world.add_camera(
        name="kinect",
        pos=list(layout.KINECT_POSITION),
        quat=[1, 0, 0, 0],  # MuJoCo cameras look along their -z: straight down
        fovy=layout.KINECT_FOVY_DEG,
    )
    _add_grasp_welds(spec, mujoco)
    return spec


def _add_hand(spec: Any, world: Any, mujoco: Any) -> None:
    """The human's gloved hand: a mocap body (moved by the script or a pointer) with a forearm."""
    hand = world.add_body(name="hand", pos=list(layout.HAND_START), mocap=True)
    glove = hand.add_geom(
        name="hand_glove",
        type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
        size=[layout.HAND_RADIUS, layout.HAND_RADIUS * 0.8, layout.HAND_RADIUS * 0.45],
        friction=[1.0, 0.01, 0.001],
    )
    glove.rgba = list(layout.GLOVE_RGBA)
    forearm = hand.add_geom(
        name="hand_forearm",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[0, -0.05, 0.03, 0, -0.32, 0.12],
        size=[0.035, 0, 0],
    )
    forearm.rgba = [0.85, 0.7, 0.6, 1]
    # Mocap bodies push dynamic ones; for carrying, a weld (see _add_grasp_welds).


def _add_grasp_welds(spec: Any, mujoco: Any) -> None:
    holders = [*(f"{arm}_link_5" for arm in layout.ARM_NAMES), "hand"]
    for holder in holders:
        for block in layout.BLOCK_NAMES:
            weld = spec.add_equality(
                name=weld_name(holder, block),
                type=mujoco.mjtEq.mjEQ_WELD,
                objtype=mujoco.mjtObj.mjOBJ_BODY,
                name1=holder,
                name2=block,
                active=False,
            )
            weld.solref = [0.01, 1.0]


def weld_name(holder: str, block: str) -> str:
    """Name of the weld that holds ``block`` to ``holder`` (an arm's link_5 or the hand)."""
    return f"hold_{holder}_{block}"


def build_model() -> Any:
    """The compiled ``mujoco.MjModel`` of the workbench."""
    return build_spec().compile()
