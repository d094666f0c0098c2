"""Demonstrations that show a motion without doing the work: the objects a lesson's skill
works on, held where they were when the lesson began and a little raised.

A staged demonstration follows object-relative keyframes. Played on the objects themselves,
a demonstration that touches its block moves it: the shipped push's last staged keyframe is
already the end of the push, so the demonstration would join the bases itself and do the
student's lesson for them; and if each round followed the block where it is now, the pushes
would add up and drift its keyframes out of reach. Anchored and raised, every round plays the
same motion just above the same place.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

from cobench.skills.features import World


class AnchoredWorld:
    """``world`` with the objects ``names`` fixed where they are at construction, ``lift``
    (m) higher."""

    def __init__(self, world: World, names: Iterable[str], lift: float = 0.0) -> None:
        self._world = world
        self._fixed: dict[str, np.ndarray] = {}
        for name in names:
            try:
                where = np.array(world.object_position(name), dtype=np.float64)
            except KeyError:
                continue
            where[2] += lift
            self._fixed[name] = where

    def object_position(self, name: str) -> npt.ArrayLike:
        """Where ``name`` was when anchored (or is now, for an object not anchored)."""
        fixed = self._fixed.get(name)
        return fixed.copy() if fixed is not None else self._world.object_position(name)
