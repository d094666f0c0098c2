"""Forward kinematics of an ``ArmSpec`` in plain numpy (no simulator).

Frames follow URDF: ``link_k = link_{k-1} @ T(origin_xyz) @ R(origin_rpy) @ Rot(axis, q_k)``,
with ``R(roll, pitch, yaw) = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (fixed axes). Poses are 4x4
homogeneous matrices; ``base`` places ``link_0`` in the world (identity: results are in the
arm's base frame).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from cobench.robot.youbot import YOUBOT_ARM, ArmSpec, JointSpec

__all__ = [
    "axis_angle_matrix",
    "check_joint_vector",
    "end_effector_position",
    "forward",
    "link_poses",
    "rpy_matrix",
    "tcp_pose",
    "tcp_position",
]

_EYE4 = np.eye(4)
_EYE4.setflags(write=False)
_EYE3 = np.eye(3)
_EYE3.setflags(write=False)

FloatArray = npt.NDArray[np.float64]


def rpy_matrix(rpy: npt.ArrayLike) -> FloatArray:
    """Rotation matrix of URDF roll-pitch-yaw angles: ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``."""
    roll, pitch, yaw = np.asarray(rpy, dtype=float)
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def axis_angle_matrix(axis: npt.ArrayLike, angle: float) -> FloatArray:
    """Rotation by ``angle`` (rad) about the unit ``axis`` (Rodrigues' formula)."""
    k, kk = _cross_matrices(axis)
    return _rodrigues(k, kk, angle)


def _cross_matrices(axis: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The cross-product matrix ``K`` of ``axis`` and ``K @ K``."""
    x, y, z = np.asarray(axis, dtype=float)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return k, k @ k


def _rodrigues(k: FloatArray, kk: FloatArray, angle: float) -> FloatArray:
    rotation: FloatArray = _EYE3 + np.sin(angle) * k + (1.0 - np.cos(angle)) * kk
    return rotation


_JOINT_CONSTANTS: dict[int, tuple[JointSpec, FloatArray, FloatArray, FloatArray]] = {}
"""Per joint, by identity: the entry holds the joint, so no other object has its id while the
entry is there."""


def _joint_constants(joint: JointSpec) -> tuple[FloatArray, FloatArray, FloatArray]:
    """What ``link_poses`` needs of a joint that does not depend on its angle: the origin's
    rotation, and the cross-product matrix of the axis and its square. Remembered for a joint
    whose origin and axis are tuples (immutable: every call would compute these very
    numbers), read-only."""
    entry = _JOINT_CONSTANTS.get(id(joint))
    if entry is not None:
        return entry[1], entry[2], entry[3]
    origin = rpy_matrix(joint.origin_rpy)
    k, kk = _cross_matrices(joint.axis)
    if type(joint.origin_rpy) is tuple and type(joint.axis) is tuple:
        for part in (origin, k, kk):
            part.setflags(write=False)
        if len(_JOINT_CONSTANTS) >= 256:
            _JOINT_CONSTANTS.clear()
        _JOINT_CONSTANTS[id(joint)] = (joint, origin, k, kk)
    return origin, k, kk


def check_joint_vector(q: npt.ArrayLike, spec: ArmSpec = YOUBOT_ARM, what: str = "q") -> FloatArray:
    """``q`` as floats of shape ``(dof,)``; ValueError if the shape is wrong or not finite."""
    try:
        arr = np.array(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be {spec.dof} joint angles (rad), got {q!r}") from exc
    if arr.shape != (spec.dof,):
        raise ValueError(f"{what} must have shape ({spec.dof},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = [spec.joints[i].name for i in np.flatnonzero(~np.isfinite(arr))]
        raise ValueError(f"{what} must be finite; not finite at {', '.join(bad)}: {arr.tolist()}")
    return arr


def _check_base(base: npt.ArrayLike) -> FloatArray:
    arr = np.asarray(base, dtype=float)
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        raise ValueError(f"base must be a finite 4x4 homogeneous transform, got {arr!r}")
    return arr


def link_poses(
    q: npt.ArrayLike, spec: ArmSpec = YOUBOT_ARM, base: npt.ArrayLike = _EYE4
) -> list[FloatArray]:
    """World poses of ``link_0`` … ``link_n`` at joint angles ``q`` (``n + 1`` 4x4 matrices)."""
    qv = check_joint_vector(q, spec)
    pose = _check_base(base).copy()
    poses = [pose]
    for joint, angle in zip(spec.joints, qv, strict=True):
        origin, k, kk = _joint_constants(joint)
        local = np.eye(4)
        local[:3, :3] = origin @ _rodrigues(k, kk, angle)
        local[:3, 3] = joint.origin_xyz
        pose = pose @ local
        poses.append(pose)
    return poses


def forward(
    q: npt.ArrayLike, spec: ArmSpec = YOUBOT_ARM, base: npt.ArrayLike = _EYE4
) -> FloatArray:
    """World pose of the last link (``link_5`` on the youBot)."""
    return link_poses(q, spec, base)[-1]


def tcp_pose(
    q: npt.ArrayLike, spec: ArmSpec = YOUBOT_ARM, base: npt.ArrayLike = _EYE4
) -> FloatArray:
    """World pose of the tool centre point: the last link's frame moved by ``tcp_offset``."""
    pose = forward(q, spec, base).copy()
    pose[:3, 3] = pose[:3, :3] @ np.asarray(spec.tcp_offset) + pose[:3, 3]
    return pose


def tcp_position(
    q: npt.ArrayLike, spec: ArmSpec = YOUBOT_ARM, base: npt.ArrayLike = _EYE4
) -> FloatArray:
    """World position of the tool centre point, between the fingers (m)."""
    return tcp_pose(q, spec, base)[:3, 3].copy()


def end_effector_position(
    q: npt.ArrayLike, spec: ArmSpec = YOUBOT_ARM, base: npt.ArrayLike = _EYE4
) -> FloatArray:
    """The end-effector position the planner samples the social force at: the TCP."""
    return tcp_position(q, spec, base)
