"""Live social force of a scripted hand: the estimator in its real-time loop, shown as text.

What ``cobench demo`` runs until the simulated workbench and web UI exist: a 30 Hz hand track
(scripted gestures with tracker noise, seeded) goes through ``SocialForceEstimator`` sample by
sample, exactly as tracker output would, and each frame shows the field and the force the
robot would read at the task's landmarks.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

import numpy as np

from cobench.apps.views.terminal import render
from cobench.scenarios.hand_paths import LANDMARKS, HandPath, construction_gestures
from cobench.socialforce import Ellipse, SocialForceEstimator, SocialForceParams

SAMPLE_RATE = 30.0
"""Hz, the Kinect's frame rate (paper §III-A)."""


@dataclass(frozen=True, slots=True)
class HandForceViewOptions:
    """How the live view runs: ``speed`` 1 is real time, 0 as fast as possible."""

    seed: int = 0
    speed: float = 1.0
    fps: float = 15.0
    loops: int = 1
    color: bool = True
    animate: bool = True
    columns: int = 92


@dataclass(frozen=True, slots=True)
class Frame:
    """One rendered moment: the inputs shown and the force read at every landmark."""

    t: float
    label: str
    hand: tuple[float, float]
    ellipse: Ellipse | None
    landmark_force: dict[str, float]


def frames(
    path: HandPath,
    params: SocialForceParams,
    rng: np.random.Generator,
    every: int = 1,
) -> list[Frame]:
    """Run the estimator over a sampled path; a ``Frame`` after every ``every``-th sample."""
    times, positions = path.sample(SAMPLE_RATE, rng)
    estimator = SocialForceEstimator(params)
    names = list(LANDMARKS)
    points = np.array([LANDMARKS[name] for name in names])
    out = []
    for k, (t, p) in enumerate(zip(times.tolist(), positions, strict=True)):
        estimator.add(t, p)
        if k % every and k != len(times) - 1:
            continue
        force = estimator.value(points)
        out.append(
            Frame(
                t=t,
                label=path.label(t),
                hand=(float(p[0]), float(p[1])),
                ellipse=estimator.ellipse(),
                landmark_force={n: float(f) for n, f in zip(names, force, strict=True)},
            )
        )
    return out


def describe(frame: Frame, columns: int = 92, color: bool = False) -> str:
    """The text of one frame: a title, the table view and the numbers under it."""
    ellipses = [] if frame.ellipse is None else [frame.ellipse]
    table = render(ellipses, frame.hand, LANDMARKS, columns=columns, color=color)
    title = f"cobench: social force of a scripted hand   t = {frame.t:5.2f} s   {frame.label}"
    hand = f"hand H ({frame.hand[0]:+.3f}, {frame.hand[1]:+.3f}) m"
    if frame.ellipse is None:
        shape = "no ellipse yet (too few samples in the window)"
    else:
        e = frame.ellipse
        shape = (
            f"ellipse centre ({e.center[0]:+.3f}, {e.center[1]:+.3f})  "
            f"semi-axes {e.axes[0]:.3f} x {e.axes[1]:.3f} m  "
            f"heading {math.degrees(e.angle):+4.0f} deg"
        )
    force = "   ".join(
        f"{name[0].upper()} {name} {value:.2f}" for name, value in frame.landmark_force.items()
    )
    return "\n".join([title, table, f"{hand}   {shape}", f"force at  {force}"])


def run(
    options: HandForceViewOptions,
    stream: TextIO = sys.stdout,
    params: SocialForceParams = SocialForceParams(),
    sleep: Callable[[float], None] = time.sleep,
) -> list[Frame]:
    """Show the live view on ``stream``; returns every frame shown (for tests and callers).

    On a terminal the view animates in place; elsewhere (a pipe, a log) one frame per second
    of motion is printed.
    """
    if options.fps <= 0 or options.speed < 0 or options.loops < 1:
        raise ValueError("fps must be > 0, speed >= 0 and loops >= 1")
    every = max(1, round(SAMPLE_RATE / options.fps))
    if not options.animate:
        every = round(SAMPLE_RATE)
    rng = np.random.default_rng(options.seed)
    path = construction_gestures()
    shown: list[Frame] = []
    for _ in range(options.loops):
        previous = 0.0
        for frame in frames(path, params, rng, every):
            if options.speed > 0:
                sleep((frame.t - previous) / options.speed)
            previous = frame.t
            text = describe(frame, options.columns, options.color)
            prefix = "\x1b[H\x1b[2J" if options.animate else ""
            stream.write(prefix + text + "\n")
            stream.flush()
            shown.append(frame)
    return shown
