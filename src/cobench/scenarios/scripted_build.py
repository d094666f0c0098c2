"""The construction task done by script on the simulated workbench, without the planner.

The human pushes the blue base against the green one; the left arm picks up the red top piece
and places it across them. Used by the demo and as a known-good reference for tests.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
from numpy.typing import NDArray

from cobench.robot.youbot import YOUBOT_ARM
from cobench.scene import layout
from cobench.sim import reach
from cobench.sim.human import HumanScript, SimulatedHuman
from cobench.sim.workbench import Workbench

FloatArray = NDArray[np.float64]

PUSH_BLUE = {
    "name": "push blue against green",
    "actions": [
        {"action": "point", "target": [0.15, 0.0], "duration": 1.5, "label": "gesture at blue"},
        {"action": "push", "block": "blue_block", "to": list(layout.JOIN_SITE), "duration": 4.0},
        {"action": "reach", "target": list(layout.HAND_START), "duration": 1.0, "label": "rest"},
    ],
}
"""The human's part, as a script (data)."""


def raised(point: FloatArray, dz: float) -> FloatArray:
    """``point`` raised by ``dz`` m."""
    return np.asarray(np.asarray(point, dtype=float) + np.array([0.0, 0.0, dz]))


def red_top_position(bench: Workbench) -> FloatArray:
    """Where the red piece rests when it bridges the two bases as they are now."""
    top = (bench.block_position("blue_block") + bench.block_position("green_block")) / 2
    top[2] = 2 * layout.BASE_HALF[2] + layout.block("red_block").half_size[2]
    return np.asarray(top)


def human_part(bench: Workbench, seed: int = 1) -> Iterator[str]:
    """Play the human's script; yields the label of the current action after each 10 ms."""
    human = SimulatedHuman(bench, HumanScript.from_dict(PUSH_BLUE), np.random.default_rng(seed))
    while not human.finished:
        bench.step(0.01)
        human.update()
        current = human.current
        yield current.label or current.kind if current is not None else "done"


def robot_part(bench: Workbench, arm: str = "left_arm") -> Iterator[str]:
    """Pick up red and place it across the bases; yields a label after each 10 ms."""
    red = bench.block_position("red_block")
    top = red_top_position(bench)
    across = (0.0, 1.0, 0.0)
    opened = YOUBOT_ARM.finger_max
    steps: list[tuple[str, Callable[[], None]]] = []

    def go(point: FloatArray, duration: float) -> Callable[[], None]:
        def command() -> None:
            q = reach.solve_world(bench, arm, point, fingers_across=across).q
            bench.arm(arm).command_joints(q, duration)

        return command

    def grip(width: float) -> Callable[[], None]:
        return lambda: bench.arm(arm).command_gripper(width)

    steps = [
        ("open the gripper", grip(opened)),
        ("above red", go(raised(red, 0.09), 1.5)),
        ("down to red", go(red, 1.0)),
        ("grasp red", grip(0.0)),
        ("lift red", go(raised(red, 0.1), 1.0)),
        ("over the bases", go(raised(top, 0.06), 1.5)),
        ("lower red", go(raised(top, 0.004), 1.0)),
        ("release red", grip(opened)),
        ("back up", go(raised(top, 0.1), 1.0)),
    ]
    controller = bench.arm(arm)
    for label, command in steps:
        command()
        settle = bench.time + 0.6
        while controller.is_moving() or bench.time < settle:
            bench.step(0.01)
            yield label


def build(bench: Workbench, seed: int = 1) -> Iterator[str]:
    """The whole task: the human's push, then the robot's placement."""
    yield from human_part(bench, seed)
    yield from robot_part(bench)
