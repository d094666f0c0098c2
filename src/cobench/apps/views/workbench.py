"""The simulated workbench live in the terminal: what ``cobench demo`` shows.

The scripted human pushes the blue base against the green one while their hand's social force
is estimated from its position at the Kinect's 30 Hz; then the left arm picks up the red piece
and places it across the bases. Each frame shows the table from above (the blocks, the arms'
grippers, the hand and its force field, as in the paper's Fig. 2), the force each block feels
and the task's predicates.

On a terminal the view takes keys (its help line says so): ``e`` or space engages the
emergency stop, which holds both arms where they are and the script with them (the hand
included) until a person releases it: ``r``, then their name and Enter (Esc cancels; a
release without a name is refused). Released, each arm sets off again for where it was
going and the script goes on.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import nullcontext
from dataclasses import dataclass
from typing import TextIO

import numpy as np

from cobench.apps.views.keys import TerminalKeys
from cobench.apps.views.terminal import render
from cobench.robot.estop import ArmHold, EStopLatch
from cobench.scenarios.scripted_build import build
from cobench.scene import layout, predicates
from cobench.sim.workbench import Workbench
from cobench.socialforce import SocialForceEstimator

SAMPLE_PERIOD = 1 / 30
"""The hand is sampled at the Kinect's frame rate."""

MARKS = {"left_arm": "1", "right_arm": "2"}

STOP_KEYS = ("e", "E", " ")
"""Keys that engage the emergency stop."""

RELEASE_KEYS = ("r", "R")
"""The key that starts a release (the releasing person's name follows)."""

KEYS_HELP = "keys: e or space EMERGENCY STOP   r release it (asks your name)   Ctrl-C quit"
"""The view's help line, shown when it takes keys."""

Keys = Callable[[], str]
"""The keys typed since the last call ("" if none)."""


class KeyStop:
    """The emergency stop from the keyboard (see the module doc): keys in, the latch moved,
    a status line out."""

    def __init__(self, latch: EStopLatch) -> None:
        self.latch = latch
        self.naming: str | None = None
        """The name typed so far while a release is being asked for."""
        self.message = ""

    def take(self, keys: str, t: float) -> None:
        """Act on ``keys``, typed at time ``t``."""
        for key in keys:
            if self.naming is not None:
                self._name(key, t)
            elif key in STOP_KEYS:
                self.latch.engage(t, "key")
                self.message = ""
            elif key in RELEASE_KEYS and self.latch.engaged:
                self.naming = ""

    def _name(self, key: str, t: float) -> None:
        assert self.naming is not None
        if key in ("\r", "\n"):
            try:
                self.latch.release(t, self.naming)
                self.message = f"released by {self.naming.strip()}"
            except ValueError as error:
                self.message = f"not released: {error}"
            self.naming = None
        elif key == "\x1b":
            self.naming, self.message = None, "release cancelled"
        elif key in ("\x7f", "\b"):
            self.naming = self.naming[:-1]
        elif key.isprintable():
            self.naming += key

    def status(self) -> str:
        """What the stop is doing, in one line."""
        if self.naming is not None:
            return f"release by (type your name, Enter; Esc cancels): {self.naming}_"
        if self.latch.engaged:
            source = self.latch.snapshot()["source"]
            held = f"EMERGENCY STOP engaged by the {source}: both arms held; r to release"
            return held + (f"   ({self.message})" if self.message else "")
        return self.message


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
    keys: Keys | None = None,
) -> dict[str, bool]:
    """Run the scripted construction, showing it; returns the final predicates. ``keys``: the
    keys typed (the emergency stop's); by default the terminal's when the view animates on
    one, else none."""
    if options.fps <= 0 or options.speed < 0:
        raise ValueError("fps must be > 0 and speed >= 0")
    live = keys is None and options.animate and sys.stdin.isatty()
    with TerminalKeys() if live else nullcontext(keys) as typed:
        return _run(options, stream, sleep, typed)


def _run(
    options: WorkbenchViewOptions,
    stream: TextIO,
    sleep: Callable[[float], None],
    keys: Keys | None,
) -> dict[str, bool]:
    bench = Workbench(seed=options.seed)
    force = SocialForceEstimator()
    stopper = KeyStop(EStopLatch())
    next_sample = 0.0
    next_frame = 0.0
    shown_at = bench.time
    for label in _obeying(bench, build(bench, seed=options.seed + 1), stopper, keys):
        if bench.time >= next_sample:
            hand = bench.hand_position()
            force.add(bench.time, hand[:2])
            next_sample += SAMPLE_PERIOD
        if bench.time >= next_frame:
            if options.speed > 0:
                sleep((bench.time - shown_at) / options.speed)
            shown_at = bench.time
            stop = None if keys is None else stopper.status()
            stream.write(
                ("\x1b[H\x1b[2J" if options.animate else "")
                + frame(bench, force, label, options, stop)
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


def _obeying(
    bench: Workbench, script: Iterator[str], stopper: KeyStop, keys: Keys | None
) -> Iterator[str]:
    """The scripted build, 10 ms at a time, under the emergency stop: while it holds, the
    bench steps with both arms held and the script waits; once released, each arm stopped
    on its way sets off again for where it was going, and the script goes on."""
    arms = {name: bench.arm(name) for name in layout.ARM_NAMES}
    hold = ArmHold(stopper.latch, arms)
    going: dict[str, tuple[np.ndarray, float]] = {}
    while True:
        if keys is not None:
            stopper.take(keys(), bench.time)
        if stopper.latch.engaged and not hold.holding:
            going = {
                name: (arm.target, arm.gripper_target)
                for name, arm in arms.items()
                if arm.is_commanded()
            }
        for change in hold.apply():
            if change.kind == "released":
                for name, (target, width) in going.items():
                    arms[name].command_joints(target, 0.0)
                    arms[name].command_gripper(width)
                going = {}
        if hold.holding:
            bench.step(0.01)
            yield "EMERGENCY STOP"
            continue
        label = next(script, None)
        if label is None:
            return
        yield label


def frame(
    bench: Workbench,
    force: SocialForceEstimator,
    label: str,
    options: WorkbenchViewOptions,
    stop: str | None = None,
) -> str:
    """One frame's text; with ``stop`` (a view that takes keys) the help line and the
    emergency stop's status under it."""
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
    if stop is not None:
        lines += [KEYS_HELP, stop]
    return "\n".join(lines)
