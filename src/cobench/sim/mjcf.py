"""Build an ``ArmSpec`` into a MuJoCo model through ``mujoco.MjSpec`` (the model editing API).

``add_arm`` adds one arm under any body of a spec that the caller owns (the workbench adds
two); ``arm_model`` compiles a world with a single arm at the origin, for inverse
kinematics and tests. Body poses come from the joint origins of the spec, with rotations
from MuJoCo's own Euler conversion (``mju_euler2Quat``, sequence ``"XYZ"``: fixed axes, as
URDF), so comparing MuJoCo's link poses with ``cobench.robot.kinematics`` checks two
independent computations from the same numbers.

Dynamics, chosen so that position control is stiff, well damped and within the youBot's
limits (tuning in ``ArmDynamics``):

- Gravity compensation (``gravcomp = 1``) is routed through the actuators
  (``actuatorgravcomp``), standing in for the drives' position loop, and the total joint
  torque is clamped to the spec's effort (``actfrcrange``), so a loaded arm can sag.
- Armature approximates the motor rotor inertia seen through the gearboxes.
- Position actuators ``{prefix}_joint_k`` with ``ctrlrange`` = joint range, ``forcerange`` =
  ±effort and critical damping (``dampratio = 1``). Their damping makes a position servo lag
  behind a moving reference (about 0.07 rad at full speed); ``tracking_ctrl`` adds the
  velocity feed-forward that removes the lag (about 3 mrad left).
- Fingers are slide joints driven by position actuators ``{prefix}_finger_l/_r`` (0 closed,
  ``finger_max`` open), force limited to ``finger_force``, with high friction and torsional
  friction (``condim = 4``) so they hold a 5 cm block.
- Geoms of one arm do not collide with each other (the youBot's joint limits keep its links
  apart; the capsules are coarser than the real shells); they collide with everything else.

Simulation options matter for grasping: MuJoCo's soft contacts let a held block creep out
of the fingers (about 4 mm/s with the default pyramidal cone). ``set_recommended_options``
(``arm_model`` uses it) picks the ``implicitfast`` integrator, a 2 ms step, the elliptic
friction cone and ``impratio = 10``, which cut the creep to about 0.3 mm/s; adding
``noslip_iterations`` stops it.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from cobench.robot.youbot import YOUBOT_ARM, ArmSpec
from cobench.sim._mujoco import mujoco as _import_mujoco

mujoco = _import_mujoco()  # through cobench.sim._mujoco, which picks the offscreen GL backend

__all__ = [
    "ArmDynamics",
    "ArmHandles",
    "add_arm",
    "arm_model",
    "set_recommended_options",
    "tracking_ctrl",
]

_PREFIX = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_LINK_RGBA = (1.0, 0.45, 0.05, 1.0)
_GRIPPER_RGBA = (0.2, 0.2, 0.2, 1.0)


@dataclass(frozen=True)
class ArmDynamics:
    """Simulation-only parameters: stiffness, damping and contact of the MuJoCo arm."""

    kp: tuple[float, ...] = (1000.0, 1000.0, 600.0, 200.0, 100.0)
    """Position gains of the joint actuators (N·m/rad)."""
    dampratio: float = 1.0
    """Damping of the joint actuators as a fraction of critical."""
    armature: tuple[float, ...] = (0.3, 0.3, 0.13, 0.05, 0.05)
    """Reflected rotor inertia per joint (kg·m²)."""
    damping: tuple[float, ...] = (0.5, 0.5, 0.3, 0.1, 0.05)
    """Viscous joint damping (N·m·s/rad)."""
    link_radius: tuple[float, ...] = (0.05, 0.04, 0.03, 0.025, 0.022, 0.02)
    """Collision capsule radii of link_0 to link_5 (m)."""
    finger_kp: float = 500.0
    """Position gain of each finger (N/m)."""
    finger_armature: float = 0.01
    """Reflected drive inertia of each finger (kg)."""
    finger_friction: tuple[float, float, float] = (1.5, 0.02, 0.001)
    """Sliding, torsional and rolling friction of the finger pads."""
    finger_solref: tuple[float, float] = (0.005, 1.0)
    """Contact time constant and damping ratio of the finger pads: stiffer than MuJoCo's
    default (0.02 s) so a grip sinks in less than a millimetre."""
    gravity_compensation: bool = True
    """Compensate gravity through the actuators (the drives' position loop)."""


@dataclass(frozen=True)
class ArmHandles:
    """Names of everything ``add_arm`` created, for lookups in the compiled model."""

    prefix: str
    bodies: tuple[str, ...]
    """``{prefix}_link_0`` … ``{prefix}_link_5``."""
    joints: tuple[str, ...]
    """``{prefix}_joint_1`` … ``{prefix}_joint_5``."""
    actuators: tuple[str, ...]
    """Position actuators of the joints, named like the joints."""
    finger_bodies: tuple[str, str]
    finger_joints: tuple[str, str]
    finger_actuators: tuple[str, str]
    tcp_site: str
    """Site at the tool centre point, ``{prefix}_tcp``."""

    @property
    def base_body(self) -> str:
        """``{prefix}_link_0``, whose frame is the arm's base frame."""
        return self.bodies[0]


def _rpy_quat(rpy: tuple[float, float, float]) -> npt.NDArray[np.float64]:
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.asarray(rpy, dtype=float), "XYZ")
    return quat


def _box_inertia(mass: float, extent: npt.NDArray[np.float64]) -> list[float]:
    x, y, z = extent
    return [mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12]


def _set_inertial(body: Any, mass: float, start: Any, end: Any, radius: float) -> None:
    """Mass at the middle of a segment, inertia of the box around the capsule on it."""
    a, b = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    body.explicitinertial = True
    body.mass = mass
    body.ipos = (a + b) / 2
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    body.inertia = _box_inertia(mass, np.abs(b - a) + 2 * radius)


def _capsule(body: Any, name: str, start: Any, end: Any, radius: float) -> None:
    a, b = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    if np.linalg.norm(b - a) < 1e-6:
        body.add_geom(
            name=name, type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=a, size=[radius, 0, 0],
            rgba=_LINK_RGBA,
        )  # fmt: skip
        return
    body.add_geom(
        name=name, type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=np.concatenate([a, b]),
        size=[radius, 0, 0], rgba=_LINK_RGBA,
    )  # fmt: skip


def _position_actuator(
    spec: Any, name: str, joint: str, kp: float, dampratio: float, ctrl: Any, force: float
) -> None:
    act = spec.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    act.set_to_position(kp=kp, dampratio=dampratio)
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.ctrlrange = ctrl
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-force, force]


def _check_dynamics(arm: ArmSpec, dyn: ArmDynamics) -> None:
    n = arm.dof
    for field_name in ("kp", "armature", "damping"):
        if len(getattr(dyn, field_name)) != n:
            raise ValueError(f"ArmDynamics.{field_name} needs {n} values, one per joint")
    if len(dyn.link_radius) != n + 1:
        raise ValueError(f"ArmDynamics.link_radius needs {n + 1} values, one per link")


def add_arm(
    spec: Any,
    parent_body: Any,
    prefix: str,
    base_pos: npt.ArrayLike = (0.0, 0.0, 0.0),
    base_quat: npt.ArrayLike = (1.0, 0.0, 0.0, 0.0),
    arm: ArmSpec = YOUBOT_ARM,
    dynamics: ArmDynamics = ArmDynamics(),
) -> ArmHandles:
    """Add ``arm`` to ``spec`` (a ``mujoco.MjSpec``) as a child of ``parent_body``.

    ``base_pos`` and ``base_quat`` (``w, x, y, z``, MuJoCo's order) place ``link_0`` in the
    parent body. Returns the names of the bodies, joints, actuators and the TCP site.
    """
    if not _PREFIX.match(prefix):
        raise ValueError(
            f"prefix must be letters, digits and '_' starting with a letter: {prefix!r}"
        )
    pos = np.asarray(base_pos, dtype=float)
    quat = np.asarray(base_quat, dtype=float)
    if pos.shape != (3,) or quat.shape != (4,) or not np.all(np.isfinite(np.r_[pos, quat])):
        raise ValueError(f"base_pos must be 3 and base_quat 4 finite numbers, got {pos}, {quat}")
    if abs(np.linalg.norm(quat) - 1.0) > 1e-6:
        raise ValueError(f"base_quat must be a unit quaternion (w, x, y, z), got {quat}")
    _check_dynamics(arm, dynamics)

    n = arm.dof
    bodies = tuple(f"{prefix}_link_{k}" for k in range(n + 1))
    joints = tuple(f"{prefix}_{j.name}" for j in arm.joints)
    radius = dynamics.link_radius
    gravcomp = 1.0 if dynamics.gravity_compensation else 0.0
    # Joint ranges are read in the spec's angle unit (MJCF's default is degrees).
    unit = np.degrees(1.0) if spec.compiler.degree else 1.0

    link = parent_body.add_body(name=bodies[0], pos=pos, quat=quat)
    first = np.asarray(arm.joints[0].origin_xyz)
    _set_inertial(link, arm.link_masses[0], (0, 0, 0), first, radius[0])
    _capsule(
        link, f"{bodies[0]}_geom", (0.0, 0.0, radius[0]), (0, 0, first[2] - radius[0]), radius[0]
    )

    for k, joint in enumerate(arm.joints, start=1):
        link = link.add_body(
            name=bodies[k], pos=joint.origin_xyz, quat=_rpy_quat(joint.origin_rpy),
            gravcomp=gravcomp,
        )  # fmt: skip
        link.add_joint(
            name=joints[k - 1], type=mujoco.mjtJoint.mjJNT_HINGE, axis=joint.axis,
            range=[joint.lower * unit, joint.upper * unit],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            armature=dynamics.armature[k - 1], damping=dynamics.damping[k - 1],
            actgravcomp=dynamics.gravity_compensation,
            actfrclimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            actfrcrange=[-joint.effort, joint.effort],
        )  # fmt: skip
        end = arm.joints[k].origin_xyz if k < n else (0.0, 0.0, arm.palm_top)
        _set_inertial(link, arm.link_masses[k], (0, 0, 0), end, radius[k])
        if k < n:
            _capsule(link, f"{bodies[k]}_geom", (0, 0, 0), end, radius[k])

    fingers = _add_gripper(link, prefix, arm, dynamics, gravcomp)

    for k, joint in enumerate(arm.joints):
        _position_actuator(
            spec, joints[k], joints[k], dynamics.kp[k], dynamics.dampratio,
            [joint.lower, joint.upper], joint.effort,
        )  # fmt: skip
    for name in fingers:
        _position_actuator(
            spec, name, name, dynamics.finger_kp, dynamics.dampratio, [0.0, arm.finger_max],
            arm.finger_force,
        )  # fmt: skip

    for a, b in itertools.combinations((*bodies, *fingers), 2):
        spec.add_exclude(bodyname1=a, bodyname2=b)

    return ArmHandles(
        prefix=prefix,
        bodies=bodies,
        joints=joints,
        actuators=joints,
        finger_bodies=fingers,
        finger_joints=fingers,
        finger_actuators=fingers,
        tcp_site=f"{prefix}_tcp",
    )


def _add_gripper(
    link: Any, prefix: str, arm: ArmSpec, dyn: ArmDynamics, gravcomp: float
) -> tuple[str, str]:
    """Palm, two sliding fingers and the TCP site on the last link (see ``youbot``)."""
    palm = np.asarray(arm.palm_size) / 2
    link.add_geom(
        name=f"{prefix}_palm", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0, palm[2]], size=palm,
        rgba=_GRIPPER_RGBA,
    )  # fmt: skip
    half = np.asarray(arm.finger_size) / 2
    names = (f"{prefix}_finger_l", f"{prefix}_finger_r")
    for name, side in zip(names, (1.0, -1.0), strict=True):
        finger = link.add_body(name=name, pos=[0, 0, arm.palm_top], gravcomp=gravcomp)
        finger.add_joint(
            name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, side, 0],
            range=[0.0, arm.finger_max], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            armature=dyn.finger_armature, damping=1.0, actgravcomp=dyn.gravity_compensation,
        )  # fmt: skip
        centre = [0.0, side * (arm.finger_gap + half[1]), half[2]]
        finger.add_geom(
            name=f"{name}_pad", type=mujoco.mjtGeom.mjGEOM_BOX, pos=centre, size=half,
            friction=dyn.finger_friction, condim=4, solref=dyn.finger_solref, rgba=_GRIPPER_RGBA,
        )  # fmt: skip
        finger.explicitinertial = True
        finger.mass = arm.finger_mass
        finger.ipos = centre
        finger.inertia = _box_inertia(arm.finger_mass, 2 * half)
    link.add_site(name=f"{prefix}_tcp", pos=arm.tcp_offset, size=[0.005, 0, 0], rgba=[0, 1, 0, 0.5])
    return names


def arm_model(
    prefix: str = "arm",
    arm: ArmSpec = YOUBOT_ARM,
    dynamics: ArmDynamics = ArmDynamics(),
) -> Any:
    """A compiled ``mujoco.MjModel`` of one arm with ``link_0`` at the world origin."""
    spec = mujoco.MjSpec()
    spec.modelname = f"{arm.name}_{prefix}"
    spec.compiler.degree = False
    set_recommended_options(spec)
    add_arm(spec, spec.worldbody, prefix, arm=arm, dynamics=dynamics)
    return spec.compile()


def set_recommended_options(spec: Any) -> None:
    """Set ``spec``'s physics options to those the arm is tuned for (see the module doc)."""
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0


def tracking_ctrl(
    model: Any, actuators: tuple[str, ...], q: npt.ArrayLike, qdot: npt.ArrayLike
) -> npt.NDArray[np.float64]:
    """Controls that make position actuators follow a reference moving at ``qdot``.

    A MuJoCo position actuator pushes ``kp * (ctrl - q) - kv * qdot``; commanding
    ``q_ref + (kv / kp) * qdot_ref`` cancels the damping term along the reference. The result
    is clipped to each actuator's ``ctrlrange``.
    """
    ids = np.array([model.actuator(name).id for name in actuators])
    kp = model.actuator_gainprm[ids, 0]
    kv = -model.actuator_biasprm[ids, 2]
    ctrl = np.asarray(q, dtype=float) + kv / kp * np.asarray(qdot, dtype=float)
    low, high = model.actuator_ctrlrange[ids].T
    return np.asarray(np.clip(ctrl, low, high), dtype=float)
