"""Posing the simulated arm for a demonstration: where each jog sends the arm, and the move.

A person teaching jogs the arm in joint space or in Cartesian space (through IK). Each
function here either gives joint angles to go to (or moves there) or raises ``ValueError``,
with a message for that person, having moved nothing; ``TrainingSession`` reports it as a
``CommandError``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.robot.controller import ArmController, validate_joint_command
from cobench.robot.youbot import YOUBOT_ARM
from cobench.sim import reach
from cobench.sim.ik import IKResult
from cobench.sim.skill_world import world_solver
from cobench.sim.workbench import Workbench

__all__ = [
    "MAX_STEP_TURN",
    "clipped_joints",
    "go_to",
    "reach_point",
    "steady_step",
]

FloatArray = NDArray[np.float64]

MAX_STEP_TURN = 0.5
"""Most a steady Cartesian step may turn any joint (rad); more means a singular pose, and is
refused."""

_FINGERS_ACROSS = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0)}
"""The world axes the fingers may be asked to close along."""


def clipped_joints(controller: ArmController) -> FloatArray:
    """The arm's joint angles clipped into their limits: a joint resting on its stop can read
    a hair past it, and a jog from there must not be refused for it."""
    lower, upper = np.array(YOUBOT_ARM.lower), np.array(YOUBOT_ARM.upper)
    return np.clip(controller.joint_positions(), lower, upper)


def go_to(bench: Workbench, arm: str, q: ArrayLike) -> None:
    """Move ``arm`` to the joint angles ``q`` as fast as it may, and let it settle."""
    target, _ = validate_joint_command(q, 0.0)
    reach.move(bench, arm, target, 0.0, settle=0.2)


def reach_point(bench: Workbench, arm: str, point: FloatArray, across: str | None) -> FloatArray:
    """Joint angles putting ``arm``'s TCP at the world ``point``, approaching from above;
    ``across`` (``"x"`` or ``"y"``): the world axis the fingers close along."""
    if across is not None and across not in _FINGERS_ACROSS:
        raise ValueError(f"the fingers close along x or y, not {across!r}")
    axis = None if across is None else _FINGERS_ACROSS[across]
    return _reached(arm, point, reach.solve_world(bench, arm, point, fingers_across=axis))


def steady_step(bench: Workbench, arm: str, delta: Sequence[float]) -> FloatArray:
    """Joint angles moving ``arm``'s TCP by ``delta`` (world, m).

    The gripper keeps its axis and the direction its fingers close along (IK seeded at the
    current pose), or else approaches from above as ``reach_point`` does: whichever turns no
    joint by more than ``MAX_STEP_TURN``. Near a singular pose (the arm straight up) a small
    step can need a joint to flip round: that is refused rather than swinging the arm.
    """
    controller = bench.arm(arm)
    q0 = clipped_joints(controller)
    target = controller.end_effector_position() + np.array(delta)
    kept = world_solver(bench, arm)(target, q0)
    down = reach.solve_world(bench, arm, target)
    solutions = [q for q in (kept, down.q if down.converged else None) if q is not None]
    if not solutions:
        return _reached(arm, target, down)  # refused: cannot reach
    turns = [float(np.max(np.abs(q - q0))) for q in solutions]
    best = int(np.argmin(turns))
    if turns[best] > MAX_STEP_TURN:
        joint = int(np.argmax(np.abs(solutions[best] - q0))) + 1
        raise ValueError(
            f"a step of {np.round(delta, 4).tolist()} m from this pose needs joint {joint} "
            f"to turn {turns[best]:.2f} rad (more than {MAX_STEP_TURN} rad: the arm is near "
            "a singular pose); nothing moved. Jog the joints away from it first"
        )
    return solutions[best]


def _reached(arm: str, point: FloatArray, result: IKResult) -> FloatArray:
    if not result.converged:
        raise ValueError(
            f"{arm} cannot reach {np.round(point, 3).tolist()} "
            f"(closest {result.position_error * 1000:.0f} mm away); nothing moved"
        )
    return result.q
