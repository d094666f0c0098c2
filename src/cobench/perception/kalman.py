"""A constant-velocity Kalman filter on a 3-D position, with time passed in explicitly.

State ``[p, v]`` (6), the white-noise-acceleration model: between measurements ``dt`` apart
the position moves by ``v·dt`` and the hand's unknown acceleration (1 σ ``acceleration_std``)
spreads the state. The axes share ``dt`` but are independent, so the filter runs as three
2x2 filters at once (vectorised over x, y, z).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


class ConstantVelocityFilter:
    """Smooths a stream of 3-D position measurements.

    Args:
        measurement_std: the measurement's noise (m, 1 σ).
        acceleration_std: the model's random acceleration (m/s², 1 σ).
        initial_speed_std: how uncertain the velocity is at the first measurement (m/s).
    """

    def __init__(
        self, measurement_std: float, acceleration_std: float, initial_speed_std: float = 1.0
    ) -> None:
        for name, value in (
            ("measurement_std", measurement_std),
            ("acceleration_std", acceleration_std),
            ("initial_speed_std", initial_speed_std),
        ):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        self.r = measurement_std**2
        self.q = acceleration_std**2
        self.initial_speed_var = initial_speed_std**2
        self._t: float | None = None
        self._p = np.zeros(3)
        self._v = np.zeros(3)
        # Per-axis covariance [[pp, pv], [pv, vv]], the same for all three axes.
        self._cov = np.zeros(3)

    @property
    def initialized(self) -> bool:
        """Whether a first measurement has been taken."""
        return self._t is not None

    @property
    def time(self) -> float | None:
        """Time of the last measurement."""
        return self._t

    @property
    def position(self) -> FloatArray:
        """The filtered position at the last measurement."""
        return self._p.copy()

    @property
    def velocity(self) -> FloatArray:
        """The filtered velocity at the last measurement."""
        return self._v.copy()

    def reset(self) -> None:
        """Forget the track."""
        self._t = None

    def predict(self, t: float) -> FloatArray:
        """Where the model puts the hand at ``t`` (no change of state); needs a measurement."""
        if self._t is None:
            raise RuntimeError("the filter has no measurement yet")
        return self._p + self._v * max(0.0, t - self._t)

    def update(self, t: float, measurement: ArrayLike) -> FloatArray:
        """Take the measurement made at ``t``; return the filtered position.

        ``ValueError`` (and no change) when ``t`` precedes the last measurement or the
        measurement is not a finite (3,) vector.
        """
        z = np.asarray(measurement, dtype=np.float64)
        if z.shape != (3,) or not np.all(np.isfinite(z)):
            raise ValueError(f"a measurement must be a finite (x, y, z), got {measurement!r}")
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        if self._t is None:
            self._t = float(t)
            self._p = z.copy()
            self._v = np.zeros(3)
            self._cov = np.array([self.r, 0.0, self.initial_speed_var])
            return self._p.copy()
        dt = float(t) - self._t
        if dt < 0:
            raise ValueError(f"measurement at t={t!r} precedes the last one (t={self._t!r})")
        pp, pv, vv = self._cov
        # Predict: F = [[1, dt], [0, 1]]; Q is the discrete (piecewise-constant) white
        # acceleration model, variance q = acceleration_std² per step.
        q = self.q
        pp = pp + 2 * dt * pv + dt * dt * vv + q * dt**4 / 4
        pv = pv + dt * vv + q * dt**3 / 2
        vv = vv + q * dt * dt
        p = self._p + self._v * dt
        # Update with H = [1, 0].
        s = pp + self.r
        k_p, k_v = pp / s, pv / s
        innovation = z - p
        self._p = p + k_p * innovation
        self._v = self._v + k_v * innovation
        self._cov = np.array([(1 - k_p) * pp, (1 - k_p) * pv, vv - k_v * pv])
        self._t = float(t)
        return self._p.copy()
