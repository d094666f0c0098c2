"""Scripted human hand motion over the table: waypoints joined by minimum-jerk reaches.

A stand-in for the tracked glove (paper §III-A) wherever a scripted human is wanted: the demo,
tests and experiments. Pure: a path is data, ``position(t)`` is a function of time, and sensor
noise comes only from the ``numpy.random.Generator`` passed to ``sample``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cobench.motion import minimum_jerk

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Waypoint:
    """Reach ``position`` (table-plane x, y in metres) in ``move`` seconds, then hold ``hold`` s."""

    position: tuple[float, float]
    move: float
    hold: float = 0.0
    label: str = ""

    def __post_init__(self) -> None:
        if len(self.position) != 2 or not all(math.isfinite(v) for v in self.position):
            raise ValueError(f"Waypoint.position must be a finite (x, y), got {self.position!r}")
        if not (math.isfinite(self.move) and self.move > 0):
            raise ValueError(f"Waypoint.move must be > 0 seconds, got {self.move!r}")
        if not (math.isfinite(self.hold) and self.hold >= 0):
            raise ValueError(f"Waypoint.hold must be >= 0 seconds, got {self.hold!r}")


@dataclass(frozen=True, slots=True)
class HandPath:
    """A hand that starts at ``start`` and visits ``waypoints`` in order."""

    start: tuple[float, float]
    waypoints: tuple[Waypoint, ...]

    def __post_init__(self) -> None:
        if not self.waypoints:
            raise ValueError("HandPath needs at least one waypoint")

    @property
    def duration(self) -> float:
        """Seconds from the start to the end of the last hold."""
        return sum(w.move + w.hold for w in self.waypoints)

    def position(self, t: float) -> tuple[float, float]:
        """Noise-free hand position at time ``t`` (clamped to the path's start and end)."""
        here = self.start
        elapsed = max(0.0, t)
        for waypoint in self.waypoints:
            if elapsed < waypoint.move:
                s = minimum_jerk(elapsed / waypoint.move)
                return (
                    here[0] + s * (waypoint.position[0] - here[0]),
                    here[1] + s * (waypoint.position[1] - here[1]),
                )
            elapsed -= waypoint.move
            here = waypoint.position
            if elapsed < waypoint.hold:
                return here
            elapsed -= waypoint.hold
        return here

    def label(self, t: float) -> str:
        """The label of the waypoint being reached for (or held) at time ``t``."""
        elapsed = max(0.0, t)
        for waypoint in self.waypoints:
            elapsed -= waypoint.move + waypoint.hold
            if elapsed < 0:
                return waypoint.label
        return self.waypoints[-1].label

    def sample(
        self, rate: float, rng: np.random.Generator, noise: float = 0.003
    ) -> tuple[FloatArray, FloatArray]:
        """Timestamps and positions at ``rate`` Hz with Gaussian tracker noise ``noise`` (m)."""
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate must be > 0 Hz, got {rate!r}")
        times = np.arange(math.floor(self.duration * rate) + 1) / rate
        clean = np.array([self.position(t) for t in times.tolist()])
        return times, clean + rng.normal(0.0, noise, clean.shape)


LANDMARKS: dict[str, tuple[float, float]] = {
    "blue_block": (0.30, 0.05),
    "green_block": (0.0, 0.08),
    "red_block": (-0.32, 0.02),
    "join_site": (0.12, 0.12),
}
"""Nominal table-plane places the scripted human gestures at (until the simulated workbench)."""


def construction_gestures() -> HandPath:
    """The instructor's gestures of the construction task (paper Fig. 4): blue, then red."""
    rest = (0.0, -0.33)
    return HandPath(
        start=rest,
        waypoints=(
            Waypoint(rest, move=0.5, hold=0.5, label="rest"),
            Waypoint(LANDMARKS["blue_block"], move=1.0, hold=0.8, label="gesture at blue_block"),
            Waypoint((0.18, -0.1), move=0.6, label="withdraw"),
            Waypoint(LANDMARKS["join_site"], move=0.8, hold=0.6, label="point at join_site"),
            Waypoint(LANDMARKS["red_block"], move=1.2, hold=0.8, label="gesture at red_block"),
            Waypoint(rest, move=1.0, hold=0.8, label="rest"),
        ),
    )
