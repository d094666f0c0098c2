"""When the soak kills a node, and which: a seeded schedule (the same seed, the same chaos).

Kills come as a Poisson process in wall time, ``every`` seconds apart on average; each picks
one of the nodes up at that moment, uniformly. Pure: time is given, randomness is the
caller's generator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class ChaosParams:
    """How often the soak kills a node.

    Attributes:
        every: mean seconds between two kills (> 0); ``math.inf``: never.
        settle: seconds after a kill before the next may come (its node is restarting).
    """

    every: float = 120.0
    settle: float = 5.0

    def __post_init__(self) -> None:
        if not (self.every > 0):
            raise ValueError(f"every must be > 0 seconds (inf: no kills), got {self.every!r}")
        if not (math.isfinite(self.settle) and self.settle >= 0):
            raise ValueError(f"settle must be a finite number of seconds >= 0, got {self.settle!r}")


class ChaosSchedule:
    """The kill times and victims of one soak.

    Args:
        params: how often.
        rng: the soak's generator for the chaos.
        start: the time the schedule starts at (s).
    """

    def __init__(self, params: ChaosParams, rng: np.random.Generator, start: float) -> None:
        self.params = params
        self.rng = rng
        self.next = self._after(start)
        """When the next kill is due."""

    def _after(self, t: float) -> float:
        if math.isinf(self.params.every):
            return math.inf
        return t + self.params.settle + float(self.rng.exponential(self.params.every))

    def due(self, now: float, candidates: Sequence[str]) -> str | None:
        """The node to kill at ``now`` (one of ``candidates``), or None if no kill is due or
        there is none to kill; a kill made schedules the next."""
        if now < self.next or not candidates:
            return None
        victim = str(candidates[int(self.rng.integers(len(candidates)))])
        self.next = self._after(now)
        return victim
