"""Forward kinematics: conventions, frames and input checks (pure numpy)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cobench.robot import YOUBOT_ARM, end_effector_position, forward, link_poses, tcp_position
from cobench.robot.kinematics import axis_angle_matrix, rpy_matrix, tcp_pose

angles = st.floats(-math.pi, math.pi, allow_nan=False)


def configurations() -> st.SearchStrategy[np.ndarray]:
    return st.tuples(*(st.floats(j.lower, j.upper) for j in YOUBOT_ARM.joints)).map(np.array)


def rx(a: float) -> np.ndarray:
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def ry(a: float) -> np.ndarray:
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def rz(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


@given(angles, angles, angles)
def test_rpy_is_urdf_fixed_axis(roll: float, pitch: float, yaw: float) -> None:
    expected = rz(yaw) @ ry(pitch) @ rx(roll)
    assert np.allclose(rpy_matrix((roll, pitch, yaw)), expected, atol=1e-12)


def test_rpy_known_values() -> None:
    # Yaw 90°: x turns to y. Roll 90° then yaw 90° (fixed axes): z -> -y -> x.
    assert np.allclose(rpy_matrix((0, 0, math.pi / 2)) @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(rpy_matrix((math.pi / 2, 0, math.pi / 2)) @ [0, 0, 1], [1, 0, 0])


@given(st.tuples(angles, angles, angles), angles)
def test_axis_angle_is_a_rotation_about_the_axis(
    direction: tuple[float, ...], angle: float
) -> None:
    axis = rpy_matrix(direction) @ [0.0, 0.0, 1.0]
    rot = axis_angle_matrix(axis, angle)
    assert np.allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    assert np.allclose(rot @ axis, axis, atol=1e-12)
    assert np.trace(rot) == pytest.approx(1 + 2 * math.cos(angle), abs=1e-9)


@given(configurations())
def test_link_poses_are_rigid_and_chained(q: np.ndarray) -> None:
    poses = link_poses(q)
    assert len(poses) == 6
    assert np.array_equal(poses[0], np.eye(4))
    for k, pose in enumerate(poses):
        assert np.allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-12)
        assert np.array_equal(pose[3], [0, 0, 0, 1])
        if k:
            # Each joint origin is its offset from the parent link, whatever the angles.
            offset = np.linalg.inv(poses[k - 1]) @ pose
            assert np.allclose(offset[:3, 3], YOUBOT_ARM.joints[k - 1].origin_xyz, atol=1e-12)
    assert np.array_equal(forward(q), poses[-1])


@given(configurations(), st.tuples(angles, angles, angles), st.tuples(*[st.floats(-2, 2)] * 3))
def test_base_moves_everything_rigidly(q: np.ndarray, rpy: tuple, xyz: tuple) -> None:
    base = np.eye(4)
    base[:3, :3], base[:3, 3] = rpy_matrix(rpy), xyz
    for local, world in zip(link_poses(q), link_poses(q, base=base), strict=True):
        assert np.allclose(base @ local, world, atol=1e-12)
    assert np.allclose(tcp_position(q, base=base), base[:3, :3] @ tcp_position(q) + xyz)


@given(configurations(), st.floats(0.0, 5.847))
def test_tcp_is_on_the_wrist_axis(q: np.ndarray, q5: float) -> None:
    # Joint 5 turns the gripper about its own axis: the TCP does not move.
    turned = q.copy()
    turned[4] = q5
    assert np.allclose(tcp_position(q), tcp_position(turned), atol=1e-12)
    pose = forward(q)
    assert np.allclose(tcp_position(q), pose[:3, 3] + 0.075 * pose[:3, 2], atol=1e-12)
    assert np.allclose(tcp_pose(q)[:3, :3], pose[:3, :3])
    assert np.array_equal(end_effector_position(q), tcp_position(q))


@given(configurations())
def test_reach_is_bounded(q: np.ndarray) -> None:
    # Link lengths from the shoulder (joint 2) to the TCP: 0.155 + 0.135 + 0.130 + 0.075.
    shoulder = link_poses(q)[2][:3, 3]
    assert np.linalg.norm(tcp_position(q) - shoulder) <= 0.155 + 0.135 + 0.1300154 + 0.075


@pytest.mark.parametrize(
    "q",
    [
        [0, 0, 0, 0],
        [0, 0, 0, 0, 0, 0],
        [[0, 0, 0, 0, 0]],
        [0, 0, float("nan"), 0, 0],
        [0, float("inf"), 0, 0, 0],
        "abcde",
        None,
    ],
)
def test_bad_joint_vectors_raise(q: object) -> None:
    with pytest.raises(ValueError, match=r"q must"):
        link_poses(q)  # type: ignore[arg-type]


def test_bad_base_raises() -> None:
    with pytest.raises(ValueError, match="base"):
        link_poses(YOUBOT_ARM.candle, base=np.eye(3))
    with pytest.raises(ValueError, match="base"):
        tcp_position(YOUBOT_ARM.candle, base=np.full((4, 4), np.nan))
