"""The robot arm: youBot numbers, kinematics, the controller boundary and its checks.

Pure numpy: the arm's description (``youbot``), its kinematics, the ``ArmController``
boundary every arm implements with command validation (``controller``, ``command_state``),
the conformance check users run on their own controller, and the emergency stop every arm
obeys (``estop``). The arm's MuJoCo model and IK are
adapters: ``cobench.sim.mjcf`` and ``cobench.sim.ik``.
"""

from __future__ import annotations

from cobench.robot.conformance import ConformanceError, ConformanceLimits, check_controller
from cobench.robot.controller import (
    ArmController,
    FakeArmController,
    GripperCommand,
    JointCommand,
    StopCommand,
    max_joint_speed_duration,
    validate_gripper_command,
    validate_joint_command,
)
from cobench.robot.estop import (
    ArmHold,
    EStopLatch,
    EStopParams,
    EStopState,
    EStopTransition,
    StopReport,
    stop_all,
)
from cobench.robot.kinematics import (
    end_effector_position,
    forward,
    link_poses,
    rpy_matrix,
    tcp_pose,
    tcp_position,
)
from cobench.robot.youbot import YOUBOT_ARM, ArmSpec, JointSpec

__all__ = [
    "YOUBOT_ARM",
    "ArmController",
    "ArmHold",
    "ArmSpec",
    "ConformanceError",
    "ConformanceLimits",
    "EStopLatch",
    "EStopParams",
    "EStopState",
    "EStopTransition",
    "FakeArmController",
    "GripperCommand",
    "JointCommand",
    "JointSpec",
    "StopCommand",
    "StopReport",
    "check_controller",
    "end_effector_position",
    "forward",
    "link_poses",
    "max_joint_speed_duration",
    "rpy_matrix",
    "stop_all",
    "tcp_pose",
    "tcp_position",
    "validate_gripper_command",
    "validate_joint_command",
]
