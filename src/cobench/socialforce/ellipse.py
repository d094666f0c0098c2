"""The social force ellipse and the pure function that fits it to a window of hand samples.

Paper §IV, docs/design.md §2: the ellipse's axes are the principal components of the recent
positions, its centre is the mean translated by the motion's inertia, and its force at a point
falls off from 1 at the centre to 0 on the boundary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.socialforce import _kernels
from cobench.socialforce.params import Falloff, SocialForceParams
from cobench.validation import is_finite_real

FloatArray = NDArray[np.float64]

SMALLEST_AXIS = 1e-9
"""Semi-axes are never shorter than this (m), so ``min_axis=0`` cannot make the ellipse singular."""

_ORTHONORMAL_TOLERANCE = 1e-6


def _frozen_vector(name: str, value: ArrayLike) -> FloatArray:
    array = np.array(value, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"Ellipse.{name} must be finite, got {array!r}")
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class Ellipse:
    """A social force ellipse in d dimensions (d = 2 on the table plane, 3 in space).

    Attributes:
        center: (d,) where the force is 1.
        axes: (d,) semi-axis lengths in metres, largest first; ``axes[i]`` goes with
            ``rotation[:, i]``.
        rotation: (d, d) orthonormal columns, a proper rotation (determinant +1).
        mean: (d,) mean of the windowed samples.
        latest: (d,) the newest windowed sample.
        falloff: ``"linear"`` or ``"step"``.
        magnitude: force at the centre, in [0, 1] (1 unless speed modulation is on).
    """

    center: FloatArray
    axes: FloatArray
    rotation: FloatArray
    mean: FloatArray
    latest: FloatArray
    falloff: Falloff = "linear"
    magnitude: float = 1.0

    def __post_init__(self) -> None:
        for name in ("center", "axes", "rotation", "mean", "latest"):
            object.__setattr__(self, name, _frozen_vector(name, getattr(self, name)))
        d = self.center.shape[0] if self.center.ndim == 1 else -1
        if d < 1:
            raise ValueError(f"Ellipse.center must have shape (d,), got {self.center.shape}")
        for name in ("axes", "mean", "latest"):
            if getattr(self, name).shape != (d,):
                raise ValueError(
                    f"Ellipse.{name} must have shape ({d},), got {getattr(self, name).shape}"
                )
        if self.rotation.shape != (d, d):
            raise ValueError(
                f"Ellipse.rotation must have shape ({d}, {d}), got {self.rotation.shape}"
            )
        if not np.all(self.axes > 0):
            raise ValueError(f"Ellipse.axes must be > 0, got {self.axes}")
        if np.any(np.diff(self.axes) > 0):
            raise ValueError(f"Ellipse.axes must be sorted largest first, got {self.axes}")
        gram = self.rotation.T @ self.rotation
        if not np.allclose(gram, np.eye(d), atol=_ORTHONORMAL_TOLERANCE):
            raise ValueError("Ellipse.rotation must have orthonormal columns")
        if np.linalg.det(self.rotation) < 0:
            raise ValueError("Ellipse.rotation must be a proper rotation (determinant +1)")
        if self.falloff not in ("linear", "step"):
            raise ValueError(f"Ellipse.falloff must be 'linear' or 'step', got {self.falloff!r}")
        if not (is_finite_real(self.magnitude) and 0.0 <= self.magnitude <= 1.0):
            raise ValueError(
                f"Ellipse.magnitude must be a number in [0, 1], got {self.magnitude!r}"
            )
        object.__setattr__(self, "magnitude", float(self.magnitude))

    @classmethod
    def _trusted(
        cls,
        center: FloatArray,
        axes: FloatArray,
        rotation: FloatArray,
        mean: FloatArray,
        latest: FloatArray,
        falloff: Falloff,
        magnitude: float,
    ) -> Ellipse:
        """Build without re-validating: for ``fit_ellipse``, whose output is valid by construction.

        Validation costs more than the fit itself, and the estimator fits on every sample.
        """
        ellipse = object.__new__(cls)
        for name, array in (
            ("center", center),
            ("axes", axes),
            ("rotation", rotation),
            ("mean", mean),
            ("latest", latest),
        ):
            array.flags.writeable = False
            object.__setattr__(ellipse, name, array)
        object.__setattr__(ellipse, "falloff", falloff)
        object.__setattr__(ellipse, "magnitude", magnitude)
        return ellipse

    @property
    def dims(self) -> int:
        """Number of spatial dimensions."""
        return int(self.center.shape[0])

    @cached_property
    def inverse(self) -> FloatArray:
        """``A = diag(1/axes) Rᵀ``: maps ``x - center`` into the unit-circle frame (``T⁻¹``)."""
        inverse = np.ascontiguousarray((self.rotation / self.axes).T)
        inverse.flags.writeable = False
        return inverse

    @property
    def angle(self) -> float:
        """2-D only: direction of the major axis, radians from +x."""
        if self.dims != 2:
            raise ValueError(
                f"Ellipse.angle is defined for 2-D ellipses, this one is {self.dims}-D"
            )
        return math.atan2(float(self.rotation[1, 0]), float(self.rotation[0, 0]))

    def value(self, points: ArrayLike) -> FloatArray:
        """Force at ``points`` shaped (N, d) or (d,): a float array (N,) in [0, 1].

        Raises:
            ValueError: wrong shape, or NaN/infinity in the points.
        """
        array = as_points(points, self.dims)
        return _kernels.value(
            array, self.center, self.inverse, self.falloff == "step", self.magnitude
        )

    def half_extent(self) -> FloatArray:
        """Half-size of the axis-aligned bounding box, per dimension."""
        return np.asarray(np.sqrt(((self.rotation * self.axes) ** 2).sum(axis=1)))

    def rasterize(self, origin: ArrayLike, resolution: float, shape: tuple[int, int]) -> FloatArray:
        """2-D only: the force on a grid, shape ``(ny, nx)``.

        Cell ``(i, j)`` holds ``value`` at
        ``origin + ((j + 0.5)·resolution, (i + 0.5)·resolution)``. Only the cells under the
        ellipse's bounding box are computed, so the cost grows with the ellipse, not the grid.
        """
        if self.dims != 2:
            raise ValueError(f"rasterize needs a 2-D ellipse, this one is {self.dims}-D")
        ox, oy = _grid_origin(origin)
        if not (
            isinstance(resolution, int | float) and math.isfinite(resolution) and resolution > 0
        ):
            raise ValueError(
                f"resolution must be a finite number > 0 (m per cell), got {resolution!r}"
            )
        ny, nx = _grid_shape(shape)
        out = np.zeros((ny, nx), dtype=np.float64)
        hx, hy = self.half_extent()
        cx, cy = float(self.center[0]), float(self.center[1])
        cols = _cell_span(cx - hx - ox, cx + hx - ox, resolution, nx)
        rows = _cell_span(cy - hy - oy, cy + hy - oy, resolution, ny)
        _kernels.raster_into(
            out,
            rows,
            cols,
            (ox, oy),
            float(resolution),
            self.center,
            self.inverse,
            self.falloff == "step",
            self.magnitude,
        )
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form, as published on ``/social_force/<agent>``."""
        return {
            "center": self.center.tolist(),
            "axes": self.axes.tolist(),
            "rotation": self.rotation.tolist(),
            "mean": self.mean.tolist(),
            "latest": self.latest.tolist(),
            "falloff": self.falloff,
            "magnitude": self.magnitude,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Ellipse:
        """Inverse of ``to_dict``; raises ``ValueError`` naming a missing or bad field."""
        missing = {"center", "axes", "rotation", "mean", "latest"} - data.keys()
        if missing:
            raise ValueError(f"ellipse message is missing field(s) {sorted(missing)}")
        return cls(
            center=data["center"],
            axes=data["axes"],
            rotation=data["rotation"],
            mean=data["mean"],
            latest=data["latest"],
            falloff=data.get("falloff", "linear"),
            magnitude=data.get("magnitude", 1.0),
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Ellipse):
            return NotImplemented
        return (
            self.falloff == other.falloff
            and self.magnitude == other.magnitude
            and all(
                np.array_equal(getattr(self, n), getattr(other, n))
                for n in ("center", "axes", "rotation", "mean", "latest")
            )
        )

    __hash__ = None  # type: ignore[assignment]


def as_points(points: ArrayLike, dims: int) -> FloatArray:
    """``points`` as a C-contiguous float64 (N, dims) array; a single (dims,) point gives N = 1."""
    array = np.asarray(points, dtype=np.float64)
    if array.ndim == 1 and array.shape[0] == dims:
        array = array.reshape(1, dims)
    if array.ndim != 2 or array.shape[1] != dims:
        raise ValueError(f"points must have shape (N, {dims}) or ({dims},), got {array.shape}")
    return np.ascontiguousarray(array)


def zero_force(points: ArrayLike, dims: int) -> FloatArray:
    """The force where there is no ellipse: zeros, after the same checks as ``Ellipse.value``."""
    array = as_points(points, dims)
    if not np.all(np.isfinite(array)):
        raise ValueError("points must be finite (got NaN or infinity)")
    return np.zeros(array.shape[0])


def _grid_origin(origin: ArrayLike) -> tuple[float, float]:
    array = np.asarray(origin, dtype=np.float64)
    if array.shape != (2,) or not np.all(np.isfinite(array)):
        raise ValueError(f"origin must be a finite (x, y) pair, got {origin!r}")
    return float(array[0]), float(array[1])


def _grid_shape(shape: tuple[int, int]) -> tuple[int, int]:
    if (
        len(shape) != 2
        or not all(isinstance(n, int | np.integer) and not isinstance(n, bool) for n in shape)
        or min(shape) < 0
    ):
        raise ValueError(f"shape must be (ny, nx) with non-negative ints, got {shape!r}")
    return int(shape[0]), int(shape[1])


def _cell_span(lo: float, hi: float, resolution: float, n: int) -> tuple[int, int]:
    """Cells whose centres ``(k + 0.5)·resolution`` may lie in [lo, hi], clipped to [0, n)."""
    with np.errstate(over="ignore"):
        lo_cell = float(np.clip(np.float64(lo) / resolution - 0.5, -1.0, n + 1.0))
        hi_cell = float(np.clip(np.float64(hi) / resolution - 0.5, -1.0, n + 1.0))
    first = max(0, math.floor(lo_cell))
    last = min(n, math.ceil(hi_cell) + 1)
    return first, max(first, last)


def fit_ellipse(
    times: ArrayLike, positions: ArrayLike, params: SocialForceParams = SocialForceParams()
) -> Ellipse | None:
    """Fit the social force ellipse to windowed samples (oldest first); None below ``min_samples``.

    Pure: the estimator selects the window, this does the geometry of docs/design.md §2 steps 2-7.
    """
    p = np.asarray(positions, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    if p.ndim != 2 or t.shape != (p.shape[0],):
        raise ValueError(f"need times (n,) and positions (n, d), got {t.shape} and {p.shape}")
    n, d = p.shape
    if n < params.min_samples or n == 0:
        return None
    mean = np.add.reduce(p, axis=0) / n  # p.mean(axis=0) without its wrapper: the same sum
    if n > 1:
        deviation = p - mean
        covariance = deviation.T @ deviation / (n - 1)
    else:
        covariance = np.zeros((d, d))
    eigenvalues, rotation = principal_axes(covariance)
    if params.axes == "sigma":
        lengths = params.sigma_scale * np.sqrt(eigenvalues)
    else:
        lengths = eigenvalues.copy()
    lengths = np.maximum(lengths, max(params.min_axis, SMALLEST_AXIS))
    latest = p[-1].copy()
    center = mean + params.lead * (latest - mean)
    if not (np.isfinite(center).all() and np.isfinite(lengths).all()):
        raise ValueError("social force samples overflowed: positions are too large to fit")
    return Ellipse._trusted(
        center, lengths, rotation, mean, latest, params.falloff, _magnitude(t, p, params)
    )


def principal_axes(covariance: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eigenvalues (descending, clipped at 0) and a proper rotation whose columns are the axes."""
    d = covariance.shape[0]
    if d == 2:
        a, b, c = float(covariance[0, 0]), float(covariance[0, 1]), float(covariance[1, 1])
        half_trace = 0.5 * (a + c)
        radius = math.hypot(0.5 * (a - c), b)
        theta = 0.5 * math.atan2(2.0 * b, a - c)
        cos, sin = math.cos(theta), math.sin(theta)
        eigenvalues = np.array([max(half_trace + radius, 0.0), max(half_trace - radius, 0.0)])
        return eigenvalues, np.array([[cos, -sin], [sin, cos]])
    eigenvalues, vectors = np.linalg.eigh(covariance)
    eigenvalues = np.maximum(eigenvalues[::-1], 0.0)
    vectors = np.ascontiguousarray(vectors[:, ::-1])
    if np.linalg.det(vectors) < 0:
        vectors[:, -1] *= -1.0
    return eigenvalues, vectors


def _magnitude(times: FloatArray, positions: FloatArray, params: SocialForceParams) -> float:
    if params.modulation == "none" or positions.shape[0] < 2:
        return 1.0
    duration = float(times[-1] - times[0])
    if duration <= 0:
        return 1.0
    path = float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())
    return min(1.0, path / duration / params.reference_speed)
