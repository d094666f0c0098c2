"""World predicates of the construction task, on hand-made world states."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cobench.scene import layout
from cobench.scene.predicates import (
    WorldState,
    bases_joined,
    block_lifted,
    block_reached,
    construction_done,
    red_on_top,
)

UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])
BASE_Z = layout.BASE_HALF[2]
RED_Z = layout.block("red_block").half_size[2]
TOP_Z = 2 * BASE_Z + RED_Z


def state(
    green=(-0.10, 0.02, BASE_Z),
    blue=(0.15, 0.0, BASE_Z),
    red=(-0.38, 0.04, RED_Z),
    quats=None,
    arms=None,
    hand=(0.0, -0.33, 0.12),
) -> WorldState:
    quats = quats or {}
    return WorldState(
        t=0.0,
        blocks={
            "green_block": np.array(green),
            "blue_block": np.array(blue),
            "red_block": np.array(red),
        },
        block_quats={n: np.array(quats.get(n, UPRIGHT)) for n in layout.BLOCK_NAMES},
        end_effectors={n: np.array((arms or {}).get(n, (0.0, 0.3, 0.4))) for n in layout.ARM_NAMES},
        hand=np.array(hand),
    )


def tilted(angle: float) -> tuple[float, float, float, float]:
    return (math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0)


def test_the_initial_layout_is_not_built() -> None:
    initial = state()
    assert not bases_joined(initial)
    assert not red_on_top(initial)
    assert not construction_done(initial)


@given(st.floats(-0.004, 0.011), st.floats(-0.02, 0.02))
def test_blue_touching_green_side_by_side_counts_as_joined(gap: float, dy: float) -> None:
    green = (-0.10, 0.02, BASE_Z)
    blue = (green[0] + 0.05 + gap, green[1] + dy, BASE_Z)
    assert bases_joined(state(green=green, blue=blue))


@pytest.mark.parametrize(
    ("blue", "quats", "why"),
    [
        ((0.0, 0.02, BASE_Z), {}, "a 5 cm gap"),
        ((-0.05, 0.06, BASE_Z), {}, "offset across"),
        ((-0.05, 0.02, BASE_Z + 0.05), {}, "stacked, not side by side"),
        ((-0.05, 0.02, BASE_Z), {"blue_block": tilted(0.5)}, "knocked over"),
        ((-0.08, 0.02, BASE_Z), {}, "overlapping"),
    ],
)
def test_bases_that_do_not_touch_properly_are_not_joined(blue, quats, why) -> None:
    assert not bases_joined(state(blue=blue, quats=quats)), why


def test_red_bridging_the_joined_bases_completes_the_construction() -> None:
    done = state(blue=(-0.05, 0.02, BASE_Z), red=(-0.075, 0.02, TOP_Z))
    assert red_on_top(done)
    assert construction_done(done)


@pytest.mark.parametrize(
    ("red", "quats"),
    [
        ((-0.075, 0.02, TOP_Z + 0.05), {}),  # still held above
        ((0.10, 0.02, TOP_Z), {}),  # beside, not on them
        ((-0.075, 0.02, TOP_Z), {"red_block": tilted(0.6)}),  # not level
        ((-0.075, 0.10, TOP_Z), {}),  # off to the side
    ],
)
def test_red_not_resting_across_the_bases_is_not_on_top(red, quats) -> None:
    assert not red_on_top(state(blue=(-0.05, 0.02, BASE_Z), red=red, quats=quats))


def test_reached_and_lifted() -> None:
    near = state(arms={"left_arm": (-0.37, 0.04, 0.05)}, hand=(0.15, 0.0, 0.06))
    assert block_reached(near, "left_arm", "red_block")
    assert not block_reached(near, "right_arm", "red_block")
    assert block_reached(near, "hand", "blue_block")
    assert not block_lifted(near, "red_block")
    assert block_lifted(state(red=(-0.38, 0.04, 0.1)), "red_block")
