"""The simulated workbench live in the terminal: what ``cobench demo`` shows.

The scripted human pushes the blue base against the green one while their hand's social force
is estimated from its position at the Kinect's 30 Hz; then the left arm picks up the red piece
and places it across the bases. Each frame shows the table from above (the blocks, the arms'
grippers, the hand and its force field, as in the paper's Fig. 2), the force each block feels
and the task's predicates.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

from cobench.apps.views.terminal import render
from cobench.scenarios.scripted_build import build
from cobench.scene import layout, predicates
from cobench.sim.workbench import Workbench
from cobench.socialforce import SocialForceEstimator

SAMPLE_PERIOD = 1 / 30
"""The hand is sampled at the Kinect's frame rate."""

MARKS = {"left_arm": "1", "right_arm": "2"}


@dataclass(frozen=True, slots=True)
class WorkbenchViewOptions:
    """``speed`` 1 is real time, 0 as fast as possible; ``fps`` frames shown per sim second."""

    seed: int = 0
    speed: float = 1.0
    fps: float = 10.0
    color: bool = True
    animate: bool = True
    columns: int = 92


def run(
    options: WorkbenchViewOptions,
    stream: TextIO = sys.stdout,
    sleep: Callable[[float], None] = time.sleep,
) -> dict[str, bool]:
    """Run the scripted construction, showing it; returns the final predicates."""
    if options.fps <= 0 or options.speed < 0:
        raise ValueError("fps must be > 0 and speed >= 0")
    bench = Workbench(seed=options.seed)
    force = SocialForceEstimator()
    next_sample = 0.0
    next_frame = 0.0
    shown_at = bench.time
    for label in build(bench, seed=options.seed + 1):
        if bench.time >= next_sample:
            hand = bench.hand_position()
            force.add(bench.time, hand[:2])
            next_sample += SAMPLE_PERIOD
        if bench.time >= next_frame:
            if options.speed > 0:
                sleep((bench.time - shown_at) / options.speed)
            shown_at = bench.time
            stream.write(
                ("\x1b[H\x1b[2J" if options.animate else "")
                + frame(bench, force, label, options)
                + "\n"
            )
            stream.flush()
            next_frame += 1 / options.fps
    state = bench.state()
    result = {
        "bases_joined": predicates.bases_joined(state),
        "red_on_top": predicates.red_on_top(state),
    }
    stream.write(
        f"t = {bench.time:.1f} s: bases joined {result['bases_joined']}, "
        f"red on top {result['red_on_top']}\n"
    )
    bench.close()
    return result


def frame(
    bench: Workbench, force: SocialForceEstimator, label: str, options: WorkbenchViewOptions
) -> str:
    """One frame's text."""
    ellipse = force.ellipse(bench.time)
    blocks = {name: bench.block_position(name) for name in layout.BLOCK_NAMES}
    marks = {name: bench.arm(name).end_effector_position() for name in layout.ARM_NAMES}
    table = render(
        [] if ellipse is None else [ellipse],
        bench.hand_position()[:2],
        {**{n: p[:2] for n, p in blocks.items()}, **{MARKS[n]: p[:2] for n, p in marks.items()}},
        columns=options.columns,
        color=options.color,
    )
    felt = force.value([p[:2] for p in blocks.values()], now=bench.time)
    state = bench.state()
    lines = [
        f"cobench: simulated workbench   t = {bench.time:5.2f} s   {label}",
        table,
        "R G B blocks   1 2 grippers of left_arm, right_arm   H hand (force in blue)",
        "force at  " + "   ".join(f"{n} {v:.2f}" for n, v in zip(blocks, felt, strict=True)),
        f"bases joined {predicates.bases_joined(state)}   red on top {predicates.red_on_top(state)}"
        f"   held {bench.held() or '-'}",
    ]
    return "\n".join(lines)
