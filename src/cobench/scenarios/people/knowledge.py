"""What a person knows about the construction task, as a participant told the task would: which
block each step is about and where it goes, and which orders of the steps are valid.

This is the task as the instructions and the table show it, never the robot's skills: a
step's place is a block where it lies now, the spot beside the green base the blue one is
pushed to, the top of the joined bases, or (for a rest) where the arm that did the role's
work was at the start of the episode.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from cobench.scenarios.people.view import PersonView, Tablet
from cobench.scene import layout, predicates

FloatArray = NDArray[np.float64]

STEP_BLOCKS: Mapping[str, str] = {
    "locate_blue": "blue_block",
    "push_blue": "blue_block",
    "pickup_red": "red_block",
    "place_red": "red_block",
}
"""The block each working step is about."""

ROLE_BLOCKS: Mapping[str, str] = {"join_bases": "blue_block", "place_top": "red_block"}
"""The block a role's work starts on."""

REST_STEPS: Mapping[str, str] = {"rest_join": "join_bases", "rest_place": "place_top"}
"""The rest steps, and the role whose arm goes back to rest."""


def join_site(view: PersonView) -> FloatArray:
    """Where the blue base goes: touching the green one along x (table plane)."""
    green = view.block("green_block")
    return np.array([green[0] + 2 * layout.BASE_HALF[0], green[1]])


def bases_top(view: PersonView) -> FloatArray:
    """The middle of the two bases (table plane): where the top piece goes."""
    return np.asarray((view.block("blue_block")[:2] + view.block("green_block")[:2]) / 2)


def step_place(view: PersonView, step: str, homes: Mapping[str, FloatArray]) -> FloatArray:
    """The table-plane point a person means when they mean ``step``.

    ``homes`` maps each role to where its arm's gripper was at rest (the person's memory).
    """
    if step in REST_STEPS:
        return np.asarray(homes[REST_STEPS[step]][:2], dtype=np.float64)
    if step == "place_red":
        return bases_top(view)
    return np.asarray(view.block(STEP_BLOCKS[step])[:2], dtype=np.float64)


def step_destination(view: PersonView, step: str) -> FloatArray | None:
    """Where a step takes its block, when that is somewhere else than the block: the spot
    beside the green base for the push (a person shows "this one, to there")."""
    return join_site(view) if step == "push_blue" else None


def world_state(view: PersonView) -> predicates.WorldState:
    """The view as the world predicates read it (what the person can judge by eye)."""
    return predicates.WorldState(
        t=view.t,
        blocks={name: sight.position for name, sight in view.blocks.items()},
        block_quats={name: sight.quat for name, sight in view.blocks.items()},
        end_effectors={name: arm.end for name, arm in view.arms.items()},
        hand=view.hand,
    )


def draw_valid_order(tablet: Tablet, rng: np.random.Generator) -> tuple[str, ...]:
    """A valid order of the task's steps, drawn uniformly among the ready steps at each turn
    (a step is ready when every precondition the tablet lists is earlier in the order)."""
    steps = list(tablet.steps())
    order: list[str] = []
    while steps:
        ready = [s for s in steps if set(tablet.nodes[s].preconditions) <= set(order)]
        if not ready:
            raise ValueError(f"the task's preconditions leave {steps} unreachable")
        choice = ready[int(rng.integers(len(ready)))]
        order.append(choice)
        steps.remove(choice)
    return tuple(order)


def arm_homes(view: PersonView, roles: Sequence[str]) -> dict[str, FloatArray]:
    """Which arm works which role, as a person guesses it from where the arms stand: the arm
    whose gripper is nearest the role's block; and where that gripper is now (at rest, when
    called at the start)."""
    homes: dict[str, FloatArray] = {}
    for role in roles:
        block = view.block(ROLE_BLOCKS[role])[:2]
        arm = min(
            view.arms, key=lambda name: float(np.linalg.norm(view.arms[name].end[:2] - block))
        )
        homes[role] = np.array(view.arms[arm].end, dtype=np.float64)
    return homes
