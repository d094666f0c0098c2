"""What the executive senses each tick: the social force, the hand stream's age and speed, per
arm the hand's distance and the arm's speed, and whether the emergency stop holds.

The executive has no sensors and no clock of its own: whoever runs it (the episode, the
executive node) measures these and hands them over with every tick.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from cobench.planning import ForceFn


@dataclass(frozen=True, slots=True)
class ArmReading:
    """What the robot senses about one arm: hand-to-arm distance (m) and arm speed (m/s)."""

    separation: float
    speed: float


@dataclass(frozen=True, slots=True)
class Senses:
    """One tick's inputs.

    Attributes:
        t: time (s).
        force: the other agents' combined social force (points (N, 2) -> (N,)).
        hand_age: seconds since the newest hand sample (``inf`` if none yet).
        hand_speed: the hand's speed (m/s), for the separation monitor.
        arms: per arm, the separation and speed; an arm not listed this tick keeps the
            separation monitor's last verdict (no reading is no news, not good news).
        told: skill node id -> force, given to the planner instead of ``force`` (a baseline
            told the person's intent, or making its own cue; see
            :attr:`cobench.planning.Observation.told`); ``None``: the planner reads ``force``.
        emergency_stop: whether the emergency stop holds the arms
            (:class:`cobench.robot.estop.EStopLatch`, applied by whoever owns them): every arm
            is held and nothing is decided until it is released.
    """

    t: float
    force: ForceFn
    hand_age: float = 0.0
    hand_speed: float = 0.0
    arms: Mapping[str, ArmReading] = field(default_factory=dict)
    told: Mapping[str, float] | None = None
    emergency_stop: bool = False


def zero_force(points: np.ndarray) -> np.ndarray:
    """No social force anywhere (the random baseline's planner input)."""
    return np.zeros(len(points))
