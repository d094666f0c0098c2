"""The simulated workbench in MuJoCo: an adapter behind the core's boundaries.

``Workbench`` holds the model (two youBot arms, three blocks, the human's hand, the overhead
Kinect) and implements the arm and camera boundaries on it; ``mjcf`` and ``ik`` are the arm's
MuJoCo model and inverse kinematics. The workbench's geometry and goal predicates are pure
and live in ``cobench.scene``. Nothing is imported here, so ``import cobench`` loads no simulator.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cobench.sim.camera import PointCloud
    from cobench.sim.workbench import Workbench

__all__ = ["PointCloud", "Workbench"]


def __getattr__(name: str) -> object:
    if name == "Workbench":
        from cobench.sim.workbench import Workbench

        return Workbench
    if name == "PointCloud":
        from cobench.sim.camera import PointCloud

        return PointCloud
    raise AttributeError(f"module 'cobench.sim' has no attribute {name!r}")
