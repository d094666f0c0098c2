"""The workbench as the skills package sees it: a ``World`` of blocks and an IK ``solve``.

``cobench.skills`` stays free of the simulator; these adapters plug a ``Workbench`` into its
trainer (``KinestheticTrainer(arm, BenchWorld(bench))``) and executor
(``SkillExecutor(arm, world=BenchWorld(bench), solve=world_solver(bench, "left_arm"))``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.robot.kinematics import tcp_pose
from cobench.sim import reach
from cobench.sim.ik import solve_ik
from cobench.sim.workbench import Workbench

FloatArray = NDArray[np.float64]

__all__ = ["BenchWorld", "arm_solver", "world_solver"]


class BenchWorld:
    """The blocks of a workbench as a ``cobench.skills.features.World``."""

    def __init__(self, bench: Workbench) -> None:
        self.bench = bench

    def object_position(self, name: str) -> FloatArray:
        """Centre of block ``name`` (world, m); ``KeyError`` listing the blocks if unknown."""
        return self.bench.block_position(name)


def world_solver(
    bench: Workbench, arm: str, tolerance: float = 1e-3
) -> Callable[[FloatArray, FloatArray], FloatArray | None]:
    """``solve(world_point, q_seed) -> q | None`` for ``arm`` of ``bench``: see
    :func:`arm_solver` (``KeyError`` now for an arm the bench does not have)."""
    bench.arm(arm)  # KeyError for an unknown arm, now rather than at the first keyframe
    return arm_solver(arm, tolerance)


def arm_solver(
    arm: str, tolerance: float = 1e-3
) -> Callable[[FloatArray, FloatArray], FloatArray | None]:
    """``solve(world_point, q_seed) -> q | None`` for the workbench arm ``arm``: IK from
    ``q_seed`` for the TCP at ``world_point``, preferring the gripper axis the seed has and
    turning joint 5 so the fingers close along the same world direction as at the seed (a
    keyframe keeps the grasp it was taught with); ``None`` if the point is out of reach.
    Needs no simulator: the arm's base pose is the layout's."""
    reach.to_base(arm, np.zeros(3))  # KeyError for an arm the layout does not have

    def solve(point: ArrayLike, seed: ArrayLike) -> FloatArray | None:
        q_seed = np.asarray(seed, dtype=np.float64)
        taught = tcp_pose(q_seed)  # in the arm's base frame, like the IK
        result = solve_ik(reach.to_base(arm, point), q_seed, taught[:3, 2], tolerance=tolerance)
        if not result.converged:
            return None
        return reach.turn_fingers(result, taught[:3, 1]).q

    return solve
