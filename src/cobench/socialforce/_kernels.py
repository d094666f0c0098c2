"""Hot loops of social force evaluation: numba kernels and the numpy reference they must match.

The value of an ellipse at ``x`` is ``f(|A (x - c)|)`` with ``A = diag(1/axes) Rᵀ`` (the inverse
of the transform that maps the unit circle onto the ellipse) and ``f`` the falloff. Over a
million points this is memory bound, so the 2-D kernel is written to be vectorised by LLVM:
one pass over the points, no branches, and a running sum of ``r²·0`` that becomes NaN exactly
when some point holds NaN or infinity (so bad input is reported without a second pass). Blocks
of points run on numba's thread pool, with no more threads than the cores other processes
leave free (:mod:`._cores`): a thread waiting for a busy core would hold up the whole launch.
numba compiles on first use and caches the machine code on disk, so later processes start
quickly. Without numba the numpy reference is used (about an
order of magnitude slower on large inputs, identical results).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobench.socialforce._cores import FreeCores, threads_for

FloatArray = NDArray[np.float64]

PARALLEL_MIN_POINTS = 65_536
"""Below this many points one thread is faster than waking the pool."""

free_cores = FreeCores()
"""The cores other processes leave free: a parallel launch uses no more threads than that."""


def _launch_threads(kernels: Any) -> int:
    """Threads for the next parallel launch: numba's thread count for the calling thread
    (``NUMBA_NUM_THREADS``, or what it set), but no more than the free cores (one, the
    caller's, when other processes keep the rest busy)."""
    return threads_for(free_cores(), kernels.numba.get_num_threads())


# numba's portable "workqueue" threading layer must not be entered from two Python threads at
# once; a lock around parallel launches keeps concurrent callers (web threads, nodes) safe.
_parallel_lock = threading.Lock()


@contextmanager
def _parallel_launch(kernels: Any, threads: int) -> Iterator[None]:
    """Hold the launch lock with numba's thread count (per calling thread) at ``threads``,
    and give the caller's own setting back afterwards."""
    numba = kernels.numba
    with _parallel_lock:
        previous = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            yield
        finally:
            numba.set_num_threads(previous)


def value_reference(
    points: FloatArray, center: FloatArray, inverse: FloatArray, step: bool, magnitude: float
) -> FloatArray:
    """Plain numpy evaluation: the definition the compiled kernels are tested against."""
    if not np.all(np.isfinite(points)):
        raise ValueError("points must be finite (got NaN or infinity)")
    with np.errstate(over="ignore", invalid="ignore"):
        local = (points - center) @ inverse.T
        r2 = np.einsum("ij,ij->i", local, local)
    r2[~np.isfinite(r2)] = np.inf  # finite but astronomically far: outside every ellipse
    out: FloatArray = (r2 <= 1.0).astype(np.float64) if step else np.maximum(0.0, 1.0 - np.sqrt(r2))
    if magnitude != 1.0:
        out *= magnitude
    return out


def _compile() -> Any:
    try:
        from cobench.socialforce import _jit
    except ImportError:  # pragma: no cover - numba is a declared dependency
        return None
    return _jit


_kernels_module: Any = None
_loaded = False


def _jit_kernels() -> Any:
    """The compiled kernels module, imported on first use; None without numba."""
    global _kernels_module, _loaded
    if not _loaded:
        _kernels_module = _compile()
        _loaded = True
    return _kernels_module


def have_jit() -> bool:
    """Whether the compiled kernels are available (numba importable)."""
    return _jit_kernels() is not None


def value(
    points: FloatArray, center: FloatArray, inverse: FloatArray, step: bool, magnitude: float
) -> FloatArray:
    """Force at each row of ``points`` (C-contiguous float64, shape (N, d)); raises on NaN/inf."""
    kernels = _jit_kernels()
    if kernels is None:
        return value_reference(points, center, inverse, step, magnitude)
    n, d = points.shape
    out = np.empty(n, dtype=np.float64)
    if d != 2:
        poison = kernels.general(points, center, inverse, step, magnitude, out)
    elif n >= PARALLEL_MIN_POINTS and (threads := _launch_threads(kernels)) > 1:
        with _parallel_launch(kernels, threads):
            poison = kernels.parallel_2d(
                points.reshape(-1), center, inverse, step, magnitude, out, 4 * threads
            )
    else:
        poison = kernels.block_2d(points.reshape(-1), center, inverse, step, magnitude, out)
    if poison != 0.0:
        bad = int(np.count_nonzero(~np.isfinite(points).all(axis=1)))
        if bad:
            raise ValueError(f"points must be finite: {bad} of {n} contain NaN or infinity")
        out[~np.isfinite(out)] = 0.0  # finite points so far away that r² overflowed: outside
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
    """Write the force at the centres of cells ``rows x cols`` of a 2-D grid into ``out``."""
    (i0, i1), (j0, j1) = rows, cols
    if i1 <= i0 or j1 <= j0:
        return
    kernels = _jit_kernels()
    if kernels is None:
        ys = origin[1] + (np.arange(i0, i1) + 0.5) * resolution
        xs = origin[0] + (np.arange(j0, j1) + 0.5) * resolution
        grid = np.stack(np.broadcast_arrays(xs[None, :], ys[:, None]), axis=-1).reshape(-1, 2)
        block = value_reference(grid, center, inverse, step, magnitude)
        out[i0:i1, j0:j1] = block.reshape(i1 - i0, j1 - j0)
        return
    with _parallel_launch(kernels, _launch_threads(kernels)):
        kernels.raster(
            out, i0, i1, j0, j1, origin[0], origin[1], resolution, center, inverse, step, magnitude
        )
