"""How one simulated person moves and reacts: the motor traits every person draws per episode,
and how they turn a reach into a duration.

The distributions are documented in ``docs/people.md``. A reach follows a minimum-jerk profile
(Flash & Hogan), whose peak speed is ``1.875 · distance / duration``; a person reaches at
their own peak speed, so a longer reach takes longer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cobench.validation import finite_above, is_finite_real

MIN_JERK_PEAK = 1.875
"""Peak over mean speed of a minimum-jerk reach."""

SHORTEST_REACH = 0.35
"""No reach, however short, takes less than this (s)."""


@dataclass(frozen=True, slots=True)
class MotorTraits:
    """How a person moves.

    Attributes:
        peak_speed: the hand's peak speed in a reach (m/s).
        reaction: seconds from seeing something to starting to act on it.
        aim_noise: standard deviation (m) of where the hand ends up around a target.
        hesitation: probability that a reach starts after a pause.
        hesitation_time: how long such a pause lasts (s, before jitter).
    """

    peak_speed: float = 0.5
    reaction: float = 0.4
    aim_noise: float = 0.004
    hesitation: float = 0.0
    hesitation_time: float = 0.5

    def __post_init__(self) -> None:
        for name in ("peak_speed", "reaction", "hesitation_time"):
            object.__setattr__(
                self, name, finite_above("MotorTraits", name, getattr(self, name), 0)
            )
        if not is_finite_real(self.aim_noise) or not 0 <= self.aim_noise < 0.1:
            raise ValueError(f"MotorTraits.aim_noise must be in [0, 0.1) m, got {self.aim_noise!r}")
        if not is_finite_real(self.hesitation) or not 0 <= self.hesitation <= 1:
            raise ValueError(f"MotorTraits.hesitation must be in [0, 1], got {self.hesitation!r}")

    def reach_time(self, distance: float) -> float:
        """Seconds a minimum-jerk reach over ``distance`` (m) takes at this person's speed."""
        return max(SHORTEST_REACH, MIN_JERK_PEAK * float(distance) / self.peak_speed)

    def reaction_time(self, rng: np.random.Generator) -> float:
        """One reaction: the person's reaction time, ±20 %."""
        return self.reaction * float(rng.uniform(0.8, 1.2))

    @staticmethod
    def draw_side(rng: np.random.Generator) -> float | None:
        """The side a person comes at places from: half of people straight from where their
        hand is (``None``), half from a side uniform over the near half of the table and its
        flanks ([-pi, pi/4] rad, 0 = +x)."""
        side = float(rng.uniform(-np.pi, 0.25 * np.pi))
        return side if rng.random() < 0.5 else None

    def pause_before_reach(self, rng: np.random.Generator) -> float:
        """Seconds of hesitation before a reach (0 most of the time)."""
        if self.hesitation <= 0 or rng.random() >= self.hesitation:
            return 0.0
        return self.hesitation_time * float(rng.uniform(0.6, 1.6))
