"""Hot loops of social force evaluation: a numba kernel and the numpy reference it must match.

The value of an ellipse at ``x`` is ``f(|A (x - c)|)`` with ``A = diag(1/axes) Rᵀ`` (the inverse
of the transform that maps the unit circle onto the ellipse) and ``f`` the falloff. Evaluating
it over a million points is memory bound; the compiled kernel reads each point once, writes
one float, and runs over the points in parallel. numba compiles on first use and caches the
machine code on disk, so later processes start quickly. Without numba the numpy reference
is used (about an order of magnitude slower on large inputs, identical results).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

PARALLEL_MIN_POINTS = 16_384
"""Below this many points a serial kernel is faster than waking the thread pool."""

# numba's portable "workqueue" threading layer must not be entered from two Python threads at
# once; a lock around parallel launches keeps concurrent callers (web threads, nodes) safe.
_parallel_lock = threading.Lock()


def value_reference(
    points: FloatArray, center: FloatArray, inverse: FloatArray, step: bool, magnitude: float
) -> FloatArray:
    """Plain numpy evaluation: the definition the compiled kernels are tested against."""
    local = (points - center) @ inverse.T
    r2 = np.einsum("ij,ij->i", local, local)
    if not np.all(np.isfinite(r2)):
        raise ValueError("points must be finite (got NaN or infinity)")
    if step:
        out = (r2 <= 1.0).astype(np.float64)
    else:
        out = np.maximum(0.0, 1.0 - np.sqrt(r2))
    if magnitude != 1.0:
        out *= magnitude
    return out


def _compile() -> tuple[Callable[..., int], Callable[..., int], Callable[..., None]] | None:
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a declared dependency
        return None

    def _value_into(
        points: Any, center: Any, inverse: Any, step: bool, magnitude: float, out: Any
    ) -> int:
        n, d = points.shape
        bad = 0
        for i in numba.prange(n):
            r2 = 0.0
            for a in range(d):
                s = 0.0
                for b in range(d):
                    s += inverse[a, b] * (points[i, b] - center[b])
                r2 += s * s
            if not (r2 < math.inf):  # NaN or infinity in the point
                bad += 1
                out[i] = 0.0
            elif step:
                out[i] = magnitude if r2 <= 1.0 else 0.0
            else:
                out[i] = magnitude * (1.0 - math.sqrt(r2)) if r2 < 1.0 else 0.0
        return bad

    def _raster_into(
        out: Any,
        i0: int,
        i1: int,
        j0: int,
        j1: int,
        origin_x: float,
        origin_y: float,
        resolution: float,
        center: Any,
        inverse: Any,
        step: bool,
        magnitude: float,
    ) -> None:
        a00, a01, a10, a11 = inverse[0, 0], inverse[0, 1], inverse[1, 0], inverse[1, 1]
        for i in numba.prange(i0, i1):
            dy = (origin_y + (i + 0.5) * resolution) - center[1]
            for j in range(j0, j1):
                dx = (origin_x + (j + 0.5) * resolution) - center[0]
                u = a00 * dx + a01 * dy
                v = a10 * dx + a11 * dy
                r2 = u * u + v * v
                if step:
                    out[i, j] = magnitude if r2 <= 1.0 else 0.0
                else:
                    out[i, j] = magnitude * (1.0 - math.sqrt(r2)) if r2 < 1.0 else 0.0

    jit_parallel = numba.njit(parallel=True, cache=True, nogil=True)
    jit_serial = numba.njit(cache=True, nogil=True)
    return jit_parallel(_value_into), jit_serial(_value_into), jit_parallel(_raster_into)


_KERNELS = _compile()
HAVE_JIT = _KERNELS is not None


def value(
    points: FloatArray, center: FloatArray, inverse: FloatArray, step: bool, magnitude: float
) -> FloatArray:
    """Force at each row of ``points`` (C-contiguous float64, shape (N, d)); raises on NaN/inf."""
    if _KERNELS is None:
        return value_reference(points, center, inverse, step, magnitude)
    value_parallel, value_serial, _ = _KERNELS
    out = np.empty(points.shape[0], dtype=np.float64)
    if points.shape[0] >= PARALLEL_MIN_POINTS:
        with _parallel_lock:
            bad = value_parallel(points, center, inverse, step, magnitude, out)
    else:
        bad = value_serial(points, center, inverse, step, magnitude, out)
    if bad:
        raise ValueError(f"points must be finite: {bad} of {points.shape[0]} contain NaN or infinity")
    return out


def raster_into(
    out: FloatArray,
    rows: tuple[int, int],
    cols: tuple[int, int],
    origin: tuple[float, float],
    resolution: float,
    center: FloatArray,
    inverse: FloatArray,
    step: bool,
    magnitude: float,
) -> None:
    """Write the force at the centres of cells ``rows × cols`` of a 2-D grid into ``out``."""
    (i0, i1), (j0, j1) = rows, cols
    if i1 <= i0 or j1 <= j0:
        return
    if _KERNELS is None:
        ys = origin[1] + (np.arange(i0, i1) + 0.5) * resolution
        xs = origin[0] + (np.arange(j0, j1) + 0.5) * resolution
        grid = np.stack(np.broadcast_arrays(xs[None, :], ys[:, None]), axis=-1).reshape(-1, 2)
        block = value_reference(grid, center, inverse, step, magnitude)
        out[i0:i1, j0:j1] = block.reshape(i1 - i0, j1 - j0)
        return
    with _parallel_lock:
        _KERNELS[2](
            out, i0, i1, j0, j1, origin[0], origin[1], resolution, center, inverse, step, magnitude
        )
