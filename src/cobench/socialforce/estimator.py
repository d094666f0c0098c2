"""Streaming social force of one agent: a bounded window of timestamped hand samples."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.socialforce.ellipse import Ellipse, fit_ellipse, zero_force
from cobench.socialforce.params import SocialForceParams

FloatArray = NDArray[np.float64]

TIME_TOLERANCE = 1e-9
"""Seconds of slack on both window bounds, so float timestamps on the boundary are included."""

_INITIAL_CAPACITY = 64


class SocialForceEstimator:
    """The social force ellipse of one agent from its recent positions.

    Samples arrive in time order (equal times allowed). Samples more than two windows older
    than the newest are dropped, so memory is bounded by the sample rate, and queries at any
    ``now`` from one window before the newest sample onwards are exact.

    Args:
        params: how the ellipse is built.
        dims: 2 for the table plane (x, y), 3 for space.
    """

    def __init__(self, params: SocialForceParams = SocialForceParams(), dims: int = 2) -> None:
        if isinstance(dims, bool) or not isinstance(dims, int) or dims < 1:
            raise ValueError(f"dims must be a positive int (2 for the table plane), got {dims!r}")
        self.params = params
        self.dims = dims
        self._times = np.empty(_INITIAL_CAPACITY)
        self._positions = np.empty((_INITIAL_CAPACITY, dims))
        self._start = 0
        self._end = 0
        self._added = 0
        self._cache: tuple[tuple[float, int], Ellipse | None] | None = None

    def __len__(self) -> int:
        """Samples currently retained."""
        return self._end - self._start

    @property
    def newest_time(self) -> float | None:
        """Time of the newest sample, or None before the first."""
        return float(self._times[self._end - 1]) if self._end > self._start else None

    def add(self, t: float, position: ArrayLike) -> None:
        """Append one sample; ``ValueError`` (and no change) on a bad time or position."""
        time = self._check_time(t)
        point = np.asarray(position, dtype=np.float64)
        if point.shape != (self.dims,):
            raise ValueError(f"position must have shape ({self.dims},), got {point.shape}")
        if not np.all(np.isfinite(point)):
            raise ValueError(f"position must be finite, got {point.tolist()}")
        self._append(np.array([time]), point.reshape(1, self.dims))

    def extend(self, times: ArrayLike, positions: ArrayLike) -> None:
        """Append samples in time order; all are checked first, so a bad one adds none."""
        t = np.asarray(times, dtype=np.float64)
        if t.ndim != 1:
            raise ValueError(f"times must have shape (n,), got {t.shape}")
        p = np.asarray(positions, dtype=np.float64)
        if p.shape != (t.shape[0], self.dims):
            raise ValueError(
                f"positions must have shape ({t.shape[0]}, {self.dims}), got {p.shape}"
            )
        if t.shape[0] == 0:
            return
        if not np.all(np.isfinite(t)):
            raise ValueError("times must be finite")
        if not np.all(np.isfinite(p)):
            raise ValueError("positions must be finite")
        if np.any(np.diff(t) < 0):
            raise ValueError("times must be in non-decreasing order")
        self._check_time(float(t[0]))
        self._append(t, p)

    def clear(self) -> None:
        """Forget every sample (e.g. when the tracker loses the hand for good)."""
        self._start = self._end = 0
        self._added += 1
        self._cache = None

    def ellipse(self, now: float | None = None) -> Ellipse | None:
        """The ellipse of the samples in ``[now - window, now]`` (None below ``min_samples``).

        ``now`` defaults to the newest sample's time; it may not precede the newest sample by
        more than one window (older history has been dropped).
        """
        if self._end == self._start:
            return None
        newest = float(self._times[self._end - 1])
        t_now = newest if now is None else self._check_now(now, newest)
        key = (t_now, self._added)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        times = self._times[self._start : self._end]
        lo = int(np.searchsorted(times, t_now - self.params.window - TIME_TOLERANCE, "left"))
        hi = int(np.searchsorted(times, t_now + TIME_TOLERANCE, "right"))
        result = None
        if hi - lo >= self.params.min_samples:
            first = self._start + lo
            result = fit_ellipse(
                self._times[first : self._start + hi],
                self._positions[first : self._start + hi],
                self.params,
            )
        self._cache = (key, result)
        return result

    def value(self, points: ArrayLike, now: float | None = None) -> FloatArray:
        """Force at ``points`` ((N, d) or (d,)) → (N,); zeros when there is no ellipse."""
        ellipse = self.ellipse(now)
        if ellipse is None:
            return zero_force(points, self.dims)
        return ellipse.value(points)

    def _check_time(self, t: float) -> float:
        if isinstance(t, bool) or not isinstance(t, int | float | np.floating | np.integer):
            raise ValueError(f"time must be a number of seconds, got {t!r}")
        time = float(t)
        if not math.isfinite(time):
            raise ValueError(f"time must be finite, got {time!r}")
        newest = self.newest_time
        if newest is not None and time < newest:
            raise ValueError(
                f"time {time!r} is older than the newest sample ({newest!r}); "
                "samples must arrive in time order"
            )
        return time

    def _check_now(self, now: float, newest: float) -> float:
        t_now = float(now)
        if not math.isfinite(t_now):
            raise ValueError(f"now must be finite, got {now!r}")
        if t_now < newest - self.params.window - TIME_TOLERANCE:
            raise ValueError(
                f"now={t_now!r} is more than one window ({self.params.window} s) before the "
                f"newest sample ({newest!r}); that history is no longer kept"
            )
        return t_now

    def _append(self, times: FloatArray, positions: FloatArray) -> None:
        count = times.shape[0]
        if self._end + count > self._times.shape[0]:
            self._make_room(count)
        self._times[self._end : self._end + count] = times
        self._positions[self._end : self._end + count] = positions
        self._end += count
        self._added += 1
        self._drop_older_than(float(times[-1]) - 2.0 * self.params.window - TIME_TOLERANCE)

    def _drop_older_than(self, horizon: float) -> None:
        kept = self._times[self._start : self._end]
        self._start += int(np.searchsorted(kept, horizon, "left"))

    def _make_room(self, count: int) -> None:
        size = self._end - self._start
        capacity = self._times.shape[0]
        while size + count > capacity // 2:
            capacity *= 2
        if capacity != self._times.shape[0]:
            times, positions = np.empty(capacity), np.empty((capacity, self.dims))
        else:
            times, positions = self._times, self._positions
        times[:size] = self._times[self._start : self._end]
        positions[:size] = self._positions[self._start : self._end]
        self._times, self._positions = times, positions
        self._start, self._end = 0, size
