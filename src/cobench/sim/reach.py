"""Reaching in the workbench's world frame: IK for a world point, and waiting for motions.

The arms' IK (``cobench.sim.ik``) works in each arm's base frame; these helpers move world
targets into it, turn the gripper about its axis so the fingers close across a block, and
play the motion on the simulator. Scripted tests, experiments and the skill executor use them.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.robot.kinematics import tcp_pose
from cobench.robot.youbot import YOUBOT_ARM
from cobench.scene import layout
from cobench.sim.ik import IKResult, solve_ik
from cobench.sim.workbench import Workbench

FloatArray = NDArray[np.float64]

DOWN = (0.0, 0.0, -1.0)
"""Approach straight down onto the table."""


def base_pose(arm: str) -> FloatArray:
    """World pose (4x4) of an arm's ``link_0``."""
    return np.asarray(layout.arm_base_pose(arm), dtype=np.float64)


def to_base(arm: str, point: ArrayLike) -> FloatArray:
    """A world point in an arm's base frame (points only: the translation is applied)."""
    pose = base_pose(arm)
    return np.asarray(pose[:3, :3].T @ (np.asarray(point, dtype=float) - pose[:3, 3]))


def solve_world(
    bench: Workbench,
    arm: str,
    point: ArrayLike,
    approach: ArrayLike | None = DOWN,
    fingers_across: ArrayLike | None = None,
) -> IKResult:
    """Joint angles putting ``arm``'s TCP at the world ``point``.

    ``approach`` is the preferred gripper axis (world). ``fingers_across`` (world, horizontal)
    is the direction the fingers should close along; joint 5, which spins the gripper about
    its axis without moving the TCP, is turned to match (within its limits).
    """
    rotation = base_pose(arm)[:3, :3]
    start = bench.arm(arm).joint_positions()
    direction = None if approach is None else rotation.T @ np.asarray(approach, dtype=float)
    result = solve_ik(to_base(arm, point), start, direction)
    if fingers_across is None:
        return result
    return turn_fingers(result, rotation.T @ np.asarray(fingers_across, dtype=float))


def turn_fingers(result: IKResult, across: FloatArray) -> IKResult:
    """``result`` with joint 5 turned so the fingers close along ``across`` (base frame).

    Joint 5 spins the gripper about its axis without moving the TCP. Unchanged if ``across``
    is along the gripper axis or no turn fits joint 5's range.
    """
    q = result.q.copy()
    pose = tcp_pose(q)
    axis, fingers = pose[:3, 2], pose[:3, 1]
    wanted = across - axis * (axis @ across)
    if np.linalg.norm(wanted) < 1e-6:
        return result
    wanted /= np.linalg.norm(wanted)
    angle = math.atan2(float(np.cross(fingers, wanted) @ axis), float(fingers @ wanted))
    joint = YOUBOT_ARM.joints[4]
    lower, upper = joint.lower, joint.upper
    for candidate in (angle, angle - math.pi, angle + math.pi):  # fingers are symmetric
        # joint 5 turns about -z of its frame, so a positive angle about the axis is -q5.
        q5 = q[4] - candidate
        if lower <= q5 <= upper:
            q[4] = q5
            return replace(result, q=q)
    return result


MOVE_TIMEOUT = 5.0
"""Seconds past its planned duration a motion may take before ``move`` stops waiting."""


def move(bench: Workbench, arm: str, q: ArrayLike, duration: float, settle: float = 0.3) -> None:
    """Command ``q`` and step the simulation until the arm arrives (plus ``settle`` s).

    ``duration`` 0 moves as fast as the joint velocity limits allow. Gives up after
    ``MOVE_TIMEOUT`` s more than the motion should take (an arm blocked by an obstacle).
    """
    controller = bench.arm(arm)
    controller.command_joints(q, duration)
    deadline = bench.time + controller.trajectory_duration + MOVE_TIMEOUT
    while controller.is_moving() and bench.time < deadline:
        bench.step(0.01)
    bench.step(settle)


def grip(bench: Workbench, arm: str, width: float, seconds: float = 0.6) -> None:
    """Command the fingers and give them ``seconds`` to get there."""
    bench.arm(arm).command_gripper(width)
    bench.step(seconds)
