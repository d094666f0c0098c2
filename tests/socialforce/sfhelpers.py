"""Shared strategies and an independent numpy reference for the social force tests.

The reference follows docs/design.md §2 literally (np.cov, np.linalg.eigh, the quadratic form of the
ellipse), so it shares no code with ``cobench.socialforce`` beyond the parameters.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from cobench.socialforce import Ellipse, SocialForceEstimator, SocialForceParams

COORD = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)
"""A position coordinate on a table: within ±2 m."""

UNIT = st.floats(-1.5, 1.5, allow_nan=False, allow_infinity=False)
"""A coordinate in the ellipse's unit-circle frame: up to 1.5 radii out, so points cross the rim."""


@st.composite
def windowed_samples(draw, dims: int = 2, min_n: int = 3, max_n: int = 25, window: float = 0.75):
    """(times, positions) whose time span fits inside one window (oldest first)."""
    n = draw(st.integers(min_n, max_n))
    positions = draw(hnp.arrays(np.float64, (n, dims), elements=COORD))
    offsets = draw(hnp.arrays(np.float64, (n,), elements=st.floats(0.0, 0.9 * window)))
    start = draw(st.floats(-100.0, 100.0))
    return start + np.sort(offsets), positions


@st.composite
def unit_frame_points(draw, dims: int = 2, max_n: int = 30):
    """(N, dims) points in the unit-circle frame of an ellipse; map with ``around``."""
    n = draw(st.integers(1, max_n))
    return draw(hnp.arrays(np.float64, (n, dims), elements=UNIT))


@st.composite
def ellipses_2d(draw, falloff: str | None = None):
    """A valid 2-D ellipse built directly (no estimator): any centre, angle and axes."""
    center = np.array([draw(COORD), draw(COORD)])
    major = draw(st.floats(0.01, 1.0))
    minor = draw(st.floats(0.01, 1.0)) * major
    minor = max(minor, 0.005)
    theta = draw(st.floats(-math.pi, math.pi))
    c, s = math.cos(theta), math.sin(theta)
    return Ellipse(
        center=center,
        axes=[major, min(minor, major)],
        rotation=[[c, -s], [s, c]],
        mean=center,
        latest=center,
        falloff=falloff or draw(st.sampled_from(["linear", "step"])),
        magnitude=draw(st.sampled_from([1.0, 0.0, 0.25, 0.7])),
    )


def around(ellipse: Ellipse, unit_points: np.ndarray) -> np.ndarray:
    """Map unit-frame points onto the ellipse: ``center + R diag(axes) u``."""
    return ellipse.center + (unit_points * ellipse.axes) @ ellipse.rotation.T


DEFAULT = SocialForceParams()


def estimator_from(times, positions, params=DEFAULT, dims: int = 2):
    est = SocialForceEstimator(params, dims=dims)
    est.extend(times, positions)
    return est


def rotation_2d(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def reference_fit(positions, params: SocialForceParams = DEFAULT):
    """(center, axes descending, Q) with ``r(x)² = (x - center)ᵀ Q (x - center)``, as in
    docs/design.md §2."""
    p = np.asarray(positions, dtype=np.float64)
    n, d = p.shape
    mean = p.mean(axis=0)
    cov = np.cov(p, rowvar=False, ddof=1).reshape(d, d) if n > 1 else np.zeros((d, d))
    lam, vectors = np.linalg.eigh(cov)
    lam = np.clip(lam, 0.0, None)
    axes = params.sigma_scale * np.sqrt(lam) if params.axes == "sigma" else lam
    axes = np.maximum(axes, max(params.min_axis, 1e-9))
    q = (vectors / axes**2) @ vectors.T
    center = mean + params.lead * (p[-1] - mean)
    return center, np.sort(axes)[::-1], q


def reference_value(center, q, points, falloff: str = "linear", magnitude: float = 1.0):
    delta = np.atleast_2d(points) - center
    r = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", delta, q, delta), 0.0))
    out = (r <= 1.0).astype(float) if falloff == "step" else np.maximum(0.0, 1.0 - r)
    return magnitude * out


def unit_radius(ellipse: Ellipse, points) -> np.ndarray:
    """``r = |T⁻¹ x|`` computed from the public fields."""
    local = ((np.atleast_2d(points) - ellipse.center) @ ellipse.rotation) / ellipse.axes
    return np.sqrt((local**2).sum(axis=1))
