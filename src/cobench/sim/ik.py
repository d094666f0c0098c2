"""Inverse kinematics of the TCP position, with an optional approach direction (mink + daqp).

What is enforced, and what is only preferred:

- **Position** of the tool centre point (``arm_tcp`` site) is the goal: ``converged`` means
  ``position_error <= tolerance``.
- **Joint limits** always hold (``mink.ConfigurationLimit``): every returned ``q`` is within
  them.
- **Approach** (optional unit vector, the direction the gripper moves along: the TCP's
  ``+z`` axis) is a soft cost (``mink.AxisAlignTask``). The youBot has 5 joints and its
  gripper axis always lies in the vertical plane through joint 1, so an approach is
  reachable only if it lies in that plane at the target (straight down always is). The
  solver first minimises position and approach error together, then, if that left the
  position outside ``tolerance``, refines the position alone from there; ``approach_error``
  (rad) reports what was achieved.

Targets are in the arm's base frame (``link_0``); the caller transforms world to base.
Unreachable targets give ``converged=False`` and the closest ``q`` found. The search starts at
``q_start``; when that does not converge (joint limits trap local solvers, e.g. targets that
need joint 1 on the far side of its range) it restarts from the postures of a fixed grid whose
TCPs lie nearest the target, so results are deterministic.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import mink
import numpy as np
import numpy.typing as npt

from cobench.robot.kinematics import FloatArray, check_joint_vector, link_poses, tcp_pose
from cobench.robot.youbot import YOUBOT_ARM, ArmSpec
from cobench.sim.mjcf import arm_model

__all__ = ["IKResult", "solve_ik"]

_PREFIX = "arm"
_RESTARTS = 4
"""Grid postures to restart from when ``q_start`` does not lead to a solution."""
_WRAP = 1e-9
"""Radians by which a restart's joint 1 may miss its lower limit and still be taken to it."""
_GOOD_APPROACH = 0.02
"""Approach error (rad) below which no further start is tried."""
_STEP = 1.0
"""Integration step of mink's velocity (a full Gauss-Newton step per iteration)."""
_SOLVED = 1024
"""Searches a solver remembers before it starts afresh."""


@dataclass(frozen=True, eq=False)
class IKResult:
    """The outcome of ``solve_ik``."""

    q: FloatArray
    """Joint angles (rad), always within the joint limits."""
    position_error: float
    """Distance from the TCP at ``q`` to the target (m)."""
    converged: bool
    """Whether ``position_error <= tolerance``."""
    iterations: int
    """Solver iterations used, over all starts."""
    approach_error: float = 0.0
    """Angle between the TCP's z axis and the requested approach (rad); 0 without one."""


class _Seeds:
    """A grid of postures of joints 2-4, with their TCP and gripper axis in ``link_1``'s frame.

    The youBot's TCP and gripper axis lie in ``link_1``'s x-z plane, so a posture fixes the
    TCP's radius and height about joint 1's axis, and joint 1 then turns it to any azimuth.
    """

    def __init__(self, arm: ArmSpec, counts: tuple[int, int, int] = (10, 16, 11)) -> None:
        self.arm = arm
        axes = [
            np.linspace(j.lower, j.upper, n) for j, n in zip(arm.joints[1:4], counts, strict=True)
        ]
        self.postures = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        tcp, axis = [], []
        q = np.zeros(arm.dof)
        for posture in self.postures:
            q[1:4] = posture
            poses = link_poses(q, arm)
            local = np.linalg.inv(poses[1]) @ tcp_pose(q, arm)
            tcp.append(local[:3, 3])
            axis.append(local[:3, 2])
        self.tcp, self.axis = np.array(tcp), np.array(axis)
        first = arm.joints[0]
        self.j1_origin = np.array(first.origin_xyz)
        self.j1_yaw = first.origin_rpy[2]
        self.j1_sign = -1.0 if first.axis[2] < 0 else 1.0

    def best(
        self, target: FloatArray, approach: FloatArray | None, q5: float, count: int
    ) -> list[FloatArray]:
        """The ``count`` grid configurations that best place the TCP (and axis) at the target."""
        rel = target - self.j1_origin
        radius, azimuth = float(np.hypot(rel[0], rel[1])), float(np.arctan2(rel[1], rel[0]))
        # Reach forward (the TCP on link_1's +x side) or over the top (on its -x side).
        side = np.where(self.tcp[:, 0] >= 0.0, 0.0, np.pi)
        yaw = azimuth + side
        q1 = np.mod(self.j1_sign * (yaw - self.j1_yaw), 2 * np.pi)
        lower, upper = self.arm.joints[0].lower, self.arm.joints[0].upper
        # A yaw a rounding error below joint 1's lower limit wraps to just under 2 pi: take
        # it back to the limit (a target straight ahead of the base needs q1 at 0 exactly).
        q1 = np.where((q1 > upper) & (q1 - 2 * np.pi >= lower - _WRAP), lower, q1)
        ok = (q1 >= lower) & (q1 <= upper)
        score = np.hypot(np.abs(self.tcp[:, 0]) - radius, self.tcp[:, 2] - rel[2])
        if approach is not None:
            # The approach in link_1's frame: rotate by -yaw about z.
            c, s = np.cos(yaw), np.sin(yaw)
            ax = c * approach[0] + s * approach[1]
            ay = -s * approach[0] + c * approach[1]
            cos = self.axis[:, 0] * ax + self.axis[:, 1] * ay + self.axis[:, 2] * approach[2]
            score = score + 0.03 * np.arccos(np.clip(cos, -1.0, 1.0))
        score = np.where(ok, score, np.inf)
        order = np.argsort(score, kind="stable")[:count]
        return [np.array([q1[i], *self.postures[i], q5]) for i in order if np.isfinite(score[i])]


class _Solver:
    """A mink problem on ``arm_model()``, built once per arm and reused under a lock."""

    def __init__(self, arm: ArmSpec) -> None:
        self.arm = arm
        self.model = arm_model(_PREFIX, arm)
        self.configuration = mink.Configuration(self.model)
        self.site = self.model.site(f"{_PREFIX}_tcp").id
        self.qadr = np.array(
            [self.model.joint(f"{_PREFIX}_{j.name}").qposadr[0] for j in arm.joints]
        )
        self.position = mink.FrameTask(
            f"{_PREFIX}_tcp", "site", position_cost=1.0, orientation_cost=0.0, lm_damping=1.0
        )
        self.approach = mink.AxisAlignTask(
            f"{_PREFIX}_tcp", "site", axis=(0.0, 0.0, 1.0), cost=0.2, lm_damping=1.0
        )
        self.limits = [mink.ConfigurationLimit(self.model)]
        self._seeds: _Seeds | None = None
        self.solved: dict[tuple[Any, ...], tuple[FloatArray, float, float, int]] = {}
        """Searches done, by their exact inputs (target, clipped start, unit approach, as
        bytes; tolerance; iterations): the same inputs give the same search, so it is run
        once (an instructor replays a demonstration's keyframes round after round)."""
        self.lock = threading.Lock()

    @property
    def seeds(self) -> _Seeds:
        """The restart grid, built on first use (most searches converge from their start)."""
        if self._seeds is None:
            self._seeds = _Seeds(self.arm)
        return self._seeds

    def starts(
        self, start: FloatArray, target: FloatArray, approach: FloatArray | None
    ) -> Iterator[FloatArray]:
        """Where the search starts: ``start``, then the grid postures best for ``target``
        (computed only if asked for)."""
        yield start
        yield from self.seeds.best(target, approach, float(start[-1]), _RESTARTS)

    def _tcp(self) -> tuple[FloatArray, FloatArray]:
        data = self.configuration.data
        return data.site_xpos[self.site].copy(), data.site_xmat[self.site].reshape(3, 3)[:, 2]

    def _q(self) -> FloatArray:
        return np.asarray(self.configuration.q[self.qadr], dtype=float).copy()

    def run(
        self,
        q: FloatArray,
        target: FloatArray,
        approach: FloatArray | None,
        tolerance: float,
        iterations: int,
    ) -> tuple[FloatArray, float, float, int]:
        """Iterate from ``q``: returns joint angles, position and approach errors, iterations.

        With an approach, up to half the iterations minimise position and approach error
        together and the rest refine the position alone.
        """
        full = np.zeros(self.model.nq)
        full[self.qadr] = q
        self.configuration.update(full)
        self.position.set_target(mink.SE3.from_translation(target))
        used = 0
        if approach is not None:
            self.approach.set_target(approach)
            used, _ = self._iterate([self.position, self.approach], target, 0.0, iterations // 2)
        more, (q_best, err) = self._iterate(
            [self.position], target, 0.1 * tolerance, iterations - used
        )
        # Integration may overshoot a limit by rounding; report the clipped pose's errors.
        q_best = np.clip(q_best, self.arm.lower, self.arm.upper)
        err, angle = self.errors(q_best, target, approach)
        return q_best, err, angle, used + more

    def errors(
        self, q: FloatArray, target: FloatArray, approach: FloatArray | None
    ) -> tuple[float, float]:
        """Position error (m) and approach error (rad, 0 without an approach) at ``q``."""
        full = np.zeros(self.model.nq)
        full[self.qadr] = q
        self.configuration.update(full)
        position, axis = self._tcp()
        err = float(np.linalg.norm(position - target))
        if approach is None:
            return err, 0.0
        return err, float(np.arccos(np.clip(axis @ approach, -1.0, 1.0)))

    def _iterate(
        self, tasks: list[Any], target: FloatArray, goal: float, budget: int
    ) -> tuple[int, tuple[FloatArray, float]]:
        """Gauss-Newton steps until the position error is below ``goal``, the steps vanish or
        the budget is spent; returns the iterations used and the closest configuration."""
        best_q, best_err = self._q(), np.inf
        used = 0
        while True:
            err = float(np.linalg.norm(self._tcp()[0] - target))
            if err < best_err:
                best_q, best_err = self._q(), err
            if err <= goal or used >= budget:
                break
            try:
                velocity = mink.solve_ik(
                    self.configuration, tasks, _STEP, "daqp", damping=1e-6, limits=self.limits
                )
            except mink.NoSolutionFound:
                break
            self.configuration.integrate_inplace(velocity, _STEP)
            used += 1
            if float(np.max(np.abs(velocity))) * _STEP < 1e-5:
                break
        return used, (best_q, best_err)


@functools.lru_cache(maxsize=8)
def _solver(arm: ArmSpec) -> _Solver:
    return _Solver(arm)


def _check_vector3(value: npt.ArrayLike, what: str) -> FloatArray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be 3 numbers, got {value!r}") from exc
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be 3 finite numbers, got {arr.tolist()}")
    return arr


def solve_ik(
    target_position: npt.ArrayLike,
    q_start: npt.ArrayLike,
    approach: npt.ArrayLike | None = None,
    arm: ArmSpec = YOUBOT_ARM,
    tolerance: float = 1e-3,
    max_iterations: int = 100,
) -> IKResult:
    """Joint angles that put the TCP at ``target_position`` (m, arm base frame).

    ``q_start`` (clipped into the joint limits) is where the search starts, so the answer is
    usually the solution nearest to it. ``approach`` is a preferred direction of the
    gripper's axis (see the module docstring). ``max_iterations`` bounds each start.
    """
    target = _check_vector3(target_position, "target_position")
    start = check_joint_vector(q_start, arm, "q_start")
    direction: FloatArray | None = None
    if approach is not None:
        direction = _check_vector3(approach, "approach")
        norm = float(np.linalg.norm(direction))
        if norm < 1e-9:
            raise ValueError("approach must be a non-zero direction")
        direction = direction / norm
    if not (np.isfinite(tolerance) and tolerance > 0.0):
        raise ValueError(f"tolerance must be a positive distance (m), got {tolerance}")
    if max_iterations < 1:
        raise ValueError(f"max_iterations must be at least 1, got {max_iterations}")

    solver = _solver(arm)
    start = np.clip(start, arm.lower, arm.upper)
    key: tuple[Any, ...] | None = None
    # Only a float tolerance and an int budget are remembered: a number of another kind may
    # equal one of them yet search otherwise (a float32 tolerance) or not hash (a 0-d array).
    if type(tolerance) is float and type(max_iterations) is int:
        key = (
            target.tobytes(),
            start.tobytes(),
            None if direction is None else direction.tobytes(),
            tolerance,
            max_iterations,
        )
    with solver.lock:
        found = None if key is None else solver.solved.get(key)
        if found is None:
            found = _search(solver, start, target, direction, tolerance, max_iterations)
            if key is not None:
                if len(solver.solved) >= _SOLVED:
                    solver.solved.clear()
                solver.solved[key] = found
    q_best, err_best, angle_best, total = found
    return IKResult(
        q=q_best.copy(),
        position_error=err_best,
        converged=err_best <= tolerance,
        iterations=total,
        approach_error=angle_best,
    )


def _search(
    solver: _Solver,
    start: FloatArray,
    target: FloatArray,
    direction: FloatArray | None,
    tolerance: float,
    max_iterations: int,
) -> tuple[FloatArray, float, float, int]:
    """The best joint angles over the starts, their position and approach errors, and the
    iterations used."""
    best: tuple[FloatArray, float, float] | None = None
    total = 0
    for seed in solver.starts(start, target, direction):
        q, err, angle, used = solver.run(seed, target, direction, tolerance, max_iterations)
        total += used
        if best is None or _better((err, angle), (best[1], best[2]), tolerance):
            best = (q, err, angle)
        if best[1] <= tolerance and best[2] <= _GOOD_APPROACH:
            break
    assert best is not None
    return best[0], best[1], best[2], total


def _better(a: tuple[float, float], b: tuple[float, float], tolerance: float) -> bool:
    """Whether (position error, approach error) ``a`` beats ``b``: converged first, then the
    smaller approach error, else the smaller position error."""
    a_ok, b_ok = a[0] <= tolerance, b[0] <= tolerance
    if a_ok != b_ok:
        return a_ok
    if a_ok:
        return a[1] < b[1] - 1e-9
    return a[0] < b[0]
