"""The youBot numbers are those of docs/design.md §6, and the candle points straight up."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cobench.robot import YOUBOT_ARM, ArmSpec, JointSpec, link_poses, tcp_position

# docs/design.md §6, verbatim: xyz (m), rpy (deg), axis, limits (rad), effort (N·m).
DESIGN = [
    ((0.024, 0, 0.096), (0, 0, 170), (0, 0, -1), (0, 5.899), 9.5),
    ((0.033, 0, 0.019), (0, -65, 0), (0, 1, 0), (0, 2.705), 9.5),
    ((0, 0, 0.155), (0, 146, 0), (0, 1, 0), (-5.184, 0), 6),
    ((0, 0, 0.135), (0, -102.5, 0), (0, 1, 0), (0, 3.578), 2),
    ((-0.002, 0, 0.130), (0, 0, 167.5), (0, 0, -1), (0, 5.847), 1),
]


@pytest.mark.parametrize("k", range(5))
def test_joints_match_design(k: int) -> None:
    xyz, rpy_deg, axis, (lower, upper), effort = DESIGN[k]
    joint = YOUBOT_ARM.joints[k]
    assert joint.name == f"joint_{k + 1}"
    assert joint.origin_xyz == pytest.approx(xyz, abs=1e-12)
    assert joint.origin_rpy == pytest.approx([math.radians(a) for a in rpy_deg], abs=1e-12)
    assert joint.axis == pytest.approx(axis)
    assert (joint.lower, joint.upper) == (lower, upper)
    assert joint.velocity == pytest.approx(math.pi / 2)
    assert joint.effort == effort


def test_masses_gripper_and_tcp() -> None:
    assert YOUBOT_ARM.link_masses == (0.961, 1.390, 1.318, 0.821, 0.769, 0.687)
    assert YOUBOT_ARM.finger_max == 0.0115
    assert YOUBOT_ARM.tcp_offset == (0.0, 0.0, 0.075)
    assert YOUBOT_ARM.dof == 5
    # The TCP lies between the fingers: above the palm, below the fingertips.
    assert YOUBOT_ARM.palm_top < YOUBOT_ARM.tcp_offset[2]
    assert YOUBOT_ARM.tcp_offset[2] < YOUBOT_ARM.palm_top + YOUBOT_ARM.finger_size[2]


def test_candle_matches_design() -> None:
    assert YOUBOT_ARM.candle[1:4] == (1.1345, -2.5482, 1.7890)
    for joint, value in zip(YOUBOT_ARM.joints, YOUBOT_ARM.candle, strict=True):
        assert joint.contains(value)


@pytest.mark.parametrize("q1", [0.0, 1.0, 2.9496, 5.899])
@pytest.mark.parametrize("q5", [0.0, 2.9234, 5.847])
def test_candle_points_straight_up(q1: float, q5: float) -> None:
    q = np.array([q1, *YOUBOT_ARM.candle[1:4], q5])
    poses = link_poses(q)
    origins = np.array([p[:3, 3] for p in poses])
    # link_2 sits on joint 2's axis; link_3..link_5 (and the TCP) are straight above it.
    column = np.vstack([origins[2:], tcp_position(q)])
    assert np.max(np.linalg.norm(column[:, :2] - origins[2, :2], axis=1)) < 0.0025
    assert np.all(np.diff(column[:, 2]) > 0.05)
    for pose in poses[2:]:
        assert pose[:3, 2] == pytest.approx([0, 0, 1], abs=1e-3)
    # Joint 1 only turns the column about the vertical axis through the base.
    assert np.hypot(*(origins[5, :2] - origins[1, :2])) == pytest.approx(0.031, abs=1e-3)


def test_candle_height() -> None:
    # Straight up: link_5 is at 0.096 + 0.019 + 0.155 + 0.135 + 0.130 m.
    top = link_poses(YOUBOT_ARM.candle)[5][2, 3]
    assert top == pytest.approx(0.535, abs=1e-3)


def test_joint_spec_validates() -> None:
    with pytest.raises(ValueError, match="lower limit"):
        JointSpec("j", (0, 0, 0), (0, 0, 0), (0, 0, 1), 1.0, 0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="unit vector"):
        JointSpec("j", (0, 0, 0), (0, 0, 0), (0, 0, 2), 0.0, 1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="positive"):
        JointSpec("j", (0, 0, 0), (0, 0, 0), (0, 0, 1), 0.0, 1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="link masses"):
        ArmSpec(joints=YOUBOT_ARM.joints, link_masses=(1.0,))


def test_specs_are_frozen_and_hashable() -> None:
    with pytest.raises(AttributeError):
        YOUBOT_ARM.finger_max = 0.02  # type: ignore[misc]
    assert hash(YOUBOT_ARM) == hash(ArmSpec(YOUBOT_ARM.joints, YOUBOT_ARM.link_masses))
