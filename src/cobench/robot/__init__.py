"""The robot arm: youBot numbers, kinematics, the controller boundary and its checks.

Pure numpy here (``youbot``, ``kinematics``, ``controller``, ``conformance``). The parts that
need MuJoCo and mink load on first use: ``add_arm`` and ``arm_model`` (``cobench.robot.mjcf``)
and ``solve_ik`` (``cobench.robot.ik``).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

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
from cobench.robot.kinematics import (
    end_effector_position,
    forward,
    link_poses,
    rpy_matrix,
    tcp_pose,
    tcp_position,
)
from cobench.robot.youbot import YOUBOT_ARM, ArmSpec, JointSpec

if TYPE_CHECKING:
    from cobench.robot.ik import IKResult, solve_ik
    from cobench.robot.mjcf import ArmDynamics, ArmHandles, add_arm, arm_model

__all__ = [
    "YOUBOT_ARM",
    "ArmController",
    "ArmDynamics",
    "ArmHandles",
    "ArmSpec",
    "ConformanceError",
    "ConformanceLimits",
    "FakeArmController",
    "GripperCommand",
    "IKResult",
    "JointCommand",
    "JointSpec",
    "StopCommand",
    "add_arm",
    "arm_model",
    "check_controller",
    "end_effector_position",
    "forward",
    "link_poses",
    "max_joint_speed_duration",
    "rpy_matrix",
    "solve_ik",
    "tcp_pose",
    "tcp_position",
    "validate_gripper_command",
    "validate_joint_command",
]

_LAZY = {
    "ArmDynamics": "cobench.robot.mjcf",
    "ArmHandles": "cobench.robot.mjcf",
    "add_arm": "cobench.robot.mjcf",
    "arm_model": "cobench.robot.mjcf",
    "IKResult": "cobench.robot.ik",
    "solve_ik": "cobench.robot.ik",
}
_HINT = {"mujoco": "pip install mujoco", "mink": "pip install mink daqp"}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'cobench.robot' has no attribute {name!r}")
    try:
        return getattr(importlib.import_module(module), name)
    except ModuleNotFoundError as exc:
        hint = _HINT.get(exc.name or "", "")
        raise ModuleNotFoundError(
            f"cobench.robot.{name} needs {exc.name} ({hint})", name=exc.name
        ) from exc
