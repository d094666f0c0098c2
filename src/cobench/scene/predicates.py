"""World predicates of the construction task, on block poses: did a skill achieve its goal?

Pure functions of a ``WorldState`` (positions in the world frame, metres), so the planner,
the executive and the tests can ask them of the simulator or of a perceived world alike.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cobench.scene import layout

FloatArray = NDArray[np.float64]

CONTACT_TOLERANCE = 0.012
"""How far apart (m) two faces may be and still count as touching."""


@dataclass(frozen=True, slots=True)
class WorldState:
    """Where things are: block centres and orientations (w, x, y, z), end effectors, hand."""

    t: float
    blocks: Mapping[str, FloatArray]
    block_quats: Mapping[str, FloatArray]
    end_effectors: Mapping[str, FloatArray]
    hand: FloatArray


def _up_axis_tilt(quat: FloatArray) -> float:
    """Angle (rad) between a block's z axis and the world's z."""
    _, x, y, _ = quat
    zz = 1.0 - 2.0 * (x * x + y * y)
    return float(np.arccos(np.clip(zz, -1.0, 1.0)))


def bases_joined(state: WorldState) -> bool:
    """Blue touches green side by side along x, both upright on the table."""
    blue, green = state.blocks["blue_block"], state.blocks["green_block"]
    half = layout.BASE_HALF
    gap = abs(blue[0] - green[0]) - 2 * half[0]
    upright = all(_up_axis_tilt(state.block_quats[b]) < 0.2 for b in ("blue_block", "green_block"))
    on_table = abs(blue[2] - half[2]) < 0.01 and abs(green[2] - half[2]) < 0.01
    return bool(
        gap < CONTACT_TOLERANCE
        and gap > -0.005
        and abs(blue[1] - green[1]) < 0.025
        and upright
        and on_table
    )


def red_on_top(state: WorldState) -> bool:
    """The red piece lies level on both bases, bridging them."""
    red = state.blocks["red_block"]
    blue, green = state.blocks["blue_block"], state.blocks["green_block"]
    red_half = layout.block("red_block").half_size
    resting_height = 2 * layout.BASE_HALF[2] + red_half[2]
    lo, hi = sorted((blue[0], green[0]))
    return bool(
        abs(red[2] - resting_height) < 0.012
        and lo - 0.01 <= red[0] <= hi + 0.01
        and abs(red[1] - (blue[1] + green[1]) / 2) < 0.03
        and _up_axis_tilt(state.block_quats["red_block"]) < 0.25
    )


def block_reached(state: WorldState, effector: str, block: str, tolerance: float = 0.04) -> bool:
    """An end effector (an arm's name, or ``"hand"``) is within ``tolerance`` of a block."""
    where = state.hand if effector == "hand" else state.end_effectors[effector]
    return bool(np.linalg.norm(where - state.blocks[block]) <= tolerance)


def block_lifted(state: WorldState, block: str, height: float = 0.02) -> bool:
    """A block is at least ``height`` above where it would rest on the table."""
    spec = layout.block(block)
    return bool(state.blocks[block][2] - spec.half_size[2] >= height)


def construction_done(state: WorldState) -> bool:
    """The whole construction task: bases joined and the top piece on them."""
    return bases_joined(state) and red_on_top(state)
