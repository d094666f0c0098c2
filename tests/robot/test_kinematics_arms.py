"""Forward kinematics of arms other than the shipped youBot: each arm gets its own joints'
frames, however its description spells them (tuples or lists)."""

from __future__ import annotations

import dataclasses

import numpy as np

from cobench.robot import YOUBOT_ARM, link_poses
from cobench.robot.kinematics import axis_angle_matrix, rpy_matrix, tcp_pose
from cobench.robot.youbot import ArmSpec

Q = np.array([j.lower + 0.37 * (j.upper - j.lower) for j in YOUBOT_ARM.joints])


def chain(q: np.ndarray, arm: ArmSpec) -> list[np.ndarray]:
    """The URDF chain written out: ``link_k = link_{k-1} @ T(xyz) @ R(rpy) @ Rot(axis, q_k)``."""
    pose = np.eye(4)
    poses = [pose]
    for joint, angle in zip(arm.joints, q, strict=True):
        local = np.eye(4)
        local[:3, :3] = rpy_matrix(joint.origin_rpy) @ axis_angle_matrix(joint.axis, angle)
        local[:3, 3] = joint.origin_xyz
        pose = pose @ local
        poses.append(pose)
    return poses


def test_an_arm_with_other_joint_frames_gets_its_own_poses() -> None:
    tilted = dataclasses.replace(
        YOUBOT_ARM,
        joints=tuple(
            dataclasses.replace(j, origin_rpy=(j.origin_rpy[0] + 0.1 * k, *j.origin_rpy[1:]))
            for k, j in enumerate(YOUBOT_ARM.joints, start=1)
        ),
    )
    for arm in (YOUBOT_ARM, tilted, YOUBOT_ARM, tilted):
        got = link_poses(Q, arm)
        for mine, written_out in zip(got, chain(Q, arm), strict=True):
            assert np.array_equal(mine, written_out)
    assert not np.allclose(tcp_pose(Q, tilted), tcp_pose(Q, YOUBOT_ARM))


def listed_youbot() -> ArmSpec:
    """The youBot with each joint's origin angles and axis as lists."""
    return dataclasses.replace(
        YOUBOT_ARM,
        joints=tuple(
            dataclasses.replace(j, origin_rpy=list(j.origin_rpy), axis=list(j.axis))  # type: ignore[arg-type]
            for j in YOUBOT_ARM.joints
        ),
    )


def test_an_arm_described_with_lists_has_the_same_kinematics_as_with_tuples() -> None:
    assert np.array_equal(tcp_pose(Q, listed_youbot()), tcp_pose(Q, YOUBOT_ARM))


def test_an_arm_described_with_lists_follows_a_change_of_its_lists() -> None:
    listed = listed_youbot()
    before = link_poses(Q, listed)
    listed.joints[1].origin_rpy[0] += 0.2  # type: ignore[index]
    listed.joints[2].axis[:] = [1.0, 0.0, 0.0]  # type: ignore[index]
    after = link_poses(Q, listed)
    assert not np.allclose(after[-1], before[-1])
    for mine, written_out in zip(after, chain(Q, listed), strict=True):
        assert np.array_equal(mine, written_out)
