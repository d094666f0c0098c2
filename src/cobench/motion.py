"""Human-like motion profiles (pure math): the minimum-jerk reach of Flash & Hogan (1985)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def minimum_jerk(s: float) -> float:
    """Normalised minimum-jerk profile on [0, 1]: the bell-shaped speed of a human reach."""
    s = min(1.0, max(0.0, s))
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def minimum_jerk_point(start: ArrayLike, end: ArrayLike, s: float) -> NDArray[np.float64]:
    """The point a fraction ``s`` of the way (in time) along a minimum-jerk reach."""
    a = np.asarray(start, dtype=np.float64)
    b = np.asarray(end, dtype=np.float64)
    return np.asarray(a + minimum_jerk(s) * (b - a))
