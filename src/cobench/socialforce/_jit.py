"""numba kernels of ``cobench.socialforce._kernels`` (imported on first use: numba is heavy).

Module-level functions so numba can cache their machine code on disk.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

# Fast-math flags that allow vectorisation (reassociation, contraction, approximate
# reciprocals) but keep NaN and infinity semantics, which the bad-input check relies on.
_FASTMATH = {"contract", "arcp", "afn", "reassoc"}
_FLAGS: dict[str, Any] = {
    "nogil": True,
    "cache": True,
    "error_model": "numpy",
    "boundscheck": False,
}


@numba.njit(fastmath=_FASTMATH, **_FLAGS)  # type: ignore[untyped-decorator]
def block_2d(flat: Any, center: Any, inverse: Any, step: bool, magnitude: float, out: Any) -> float:
    cx, cy = center[0], center[1]
    a00, a01, a10, a11 = inverse[0, 0], inverse[0, 1], inverse[1, 0], inverse[1, 1]
    poison = 0.0
    if step:
        for i in range(out.shape[0]):
            dx = flat[2 * i] - cx
            dy = flat[2 * i + 1] - cy
            u = a00 * dx + a01 * dy
            v = a10 * dx + a11 * dy
            r2 = u * u + v * v
            poison += r2 * 0.0
            out[i] = magnitude * (r2 <= 1.0)
    else:
        for i in range(out.shape[0]):
            dx = flat[2 * i] - cx
            dy = flat[2 * i + 1] - cy
            u = a00 * dx + a01 * dy
            v = a10 * dx + a11 * dy
            r2 = u * u + v * v
            poison += r2 * 0.0
            out[i] = magnitude * (1.0 - math.sqrt(min(r2, 1.0)))
    return poison


@numba.njit(parallel=True, **_FLAGS)  # type: ignore[untyped-decorator]
def parallel_2d(
    flat: Any, center: Any, inverse: Any, step: bool, magnitude: float, out: Any, blocks: int
) -> float:
    n = out.shape[0]
    size = (n + blocks - 1) // blocks
    poison = np.zeros(blocks)
    for k in numba.prange(blocks):
        lo = min(n, k * size)
        hi = min(n, lo + size)
        poison[k] = block_2d(flat[2 * lo : 2 * hi], center, inverse, step, magnitude, out[lo:hi])
    return float(poison.sum())


@numba.njit(**_FLAGS)  # type: ignore[untyped-decorator]
def general(
    points: Any, center: Any, inverse: Any, step: bool, magnitude: float, out: Any
) -> float:
    n, d = points.shape
    poison = 0.0
    for i in range(n):
        r2 = 0.0
        for a in range(d):
            s = 0.0
            for b in range(d):
                s += inverse[a, b] * (points[i, b] - center[b])
            r2 += s * s
        poison += r2 * 0.0
        if step:
            out[i] = magnitude if r2 <= 1.0 else 0.0
        else:
            out[i] = magnitude * (1.0 - math.sqrt(min(r2, 1.0)))
    return poison


@numba.njit(parallel=True, **_FLAGS)  # type: ignore[untyped-decorator]
def raster(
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
                out[i, j] = magnitude * (1.0 - math.sqrt(min(r2, 1.0)))
