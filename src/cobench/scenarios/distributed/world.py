"""The world as it crosses the bus from the simulator node to the executive node: exact JSON
of the workbench's state, and the executive's view of it."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobench.scene.predicates import WorldState
from cobench.sim.workbench import Workbench

FloatArray = NDArray[np.float64]


def world_message(bench: Workbench) -> dict[str, Any]:
    """The world the executive reads, now (JSON; every float exact)."""
    state = bench.state()

    def lists(mapping: Mapping[str, FloatArray]) -> dict[str, list[float]]:
        return {name: [float(v) for v in value] for name, value in mapping.items()}

    return {
        "t": state.t,
        "blocks": lists(state.blocks),
        "block_quats": lists(state.block_quats),
        "end_effectors": lists(state.end_effectors),
        "hand": [float(v) for v in state.hand],
    }


def world_state(world: Mapping[str, Any]) -> WorldState:
    """The ``WorldState`` of a :func:`world_message`."""

    def arrays(mapping: Mapping[str, list[float]]) -> dict[str, FloatArray]:
        return {name: np.array(value, dtype=np.float64) for name, value in mapping.items()}

    return WorldState(
        t=float(world["t"]),
        blocks=arrays(world["blocks"]),
        block_quats=arrays(world["block_quats"]),
        end_effectors=arrays(world["end_effectors"]),
        hand=np.array(world["hand"], dtype=np.float64),
    )


class SnapshotWorld:
    """The blocks of the latest tick's world, as a ``cobench.skills.features.World``."""

    def __init__(self, world: Mapping[str, Any]) -> None:
        self.world = world

    def object_position(self, name: str) -> FloatArray:
        """Centre of block ``name`` (m); ``KeyError`` listing the blocks if unknown."""
        blocks = self.world.get("blocks", {})
        if name not in blocks:
            raise KeyError(f"no object {name!r} in the world; the blocks are {sorted(blocks)}")
        return np.array(blocks[name], dtype=np.float64)
