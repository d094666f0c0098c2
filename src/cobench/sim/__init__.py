"""The simulated workbench in MuJoCo (``cobench.robot``'s arm model and IK use MuJoCo too).

``Workbench`` holds the model (two youBot arms, three blocks, the human's hand, the overhead
Kinect); ``predicates`` says whether the construction task's goals hold.
"""

from cobench.sim.camera import PointCloud
from cobench.sim.predicates import (
    WorldState,
    bases_joined,
    block_lifted,
    block_reached,
    construction_done,
    red_on_top,
)

__all__ = [
    "PointCloud",
    "Workbench",
    "WorldState",
    "bases_joined",
    "block_lifted",
    "block_reached",
    "construction_done",
    "red_on_top",
]


def __getattr__(name: str) -> object:
    if name == "Workbench":
        from cobench.sim.workbench import Workbench

        return Workbench
    raise AttributeError(name)
