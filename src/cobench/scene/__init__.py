"""The workbench's geometry and goals, as pure numbers: no simulator.

``layout`` says where the table, the arms, the blocks and the camera are; ``predicates``
say whether the construction task's goals hold in a ``WorldState`` (a snapshot the simulator,
a real camera or a recording gives). The simulator builds its model from ``layout``; the
skills, the perception and the scenarios read it.
"""

from cobench.scene.predicates import (
    WorldState,
    bases_joined,
    block_lifted,
    block_reached,
    construction_done,
    red_on_top,
)

__all__ = [
    "WorldState",
    "bases_joined",
    "block_lifted",
    "block_reached",
    "construction_done",
    "red_on_top",
]
