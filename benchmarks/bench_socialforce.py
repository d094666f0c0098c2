"""Social force: evaluation throughput, rasterization and streaming cost against their targets.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_socialforce.py``.
"""

from __future__ import annotations

import math
import statistics
import subprocess
import sys
import time

import numpy as np

from _harness import median_seconds, report
from cobench.socialforce import SocialForceEstimator, fit_ellipse
from cobench.socialforce._kernels import have_jit

TABLE = (1.83, 0.762)
N_POINTS = 1_000_000


def hand_ellipse() -> object:
    """A hand-sized ellipse: a 30 Hz reach of 0.75 s across the table, with tracker noise."""
    rng = np.random.default_rng(7)
    t = np.arange(23) / 30.0
    path = np.stack([0.1 + 0.25 * t, -0.1 + 0.1 * t], axis=1)
    return fit_ellipse(t, path + rng.normal(0.0, 0.003, path.shape))


def naive_value(ellipse: object, points: np.ndarray) -> list[float]:
    """Per-point Python loop: the cost of writing the definition down directly."""
    out = []
    c = ellipse.center  # type: ignore[attr-defined]
    a = ellipse.inverse  # type: ignore[attr-defined]
    for x, y in points.tolist():
        dx, dy = x - c[0], y - c[1]
        u = a[0, 0] * dx + a[0, 1] * dy
        v = a[1, 0] * dx + a[1, 1] * dy
        out.append(max(0.0, 1.0 - math.sqrt(u * u + v * v)))
    return out


def bench_value(ellipse: object) -> None:
    rng = np.random.default_rng(0)
    points = rng.uniform((-0.915, -0.381), (0.915, 0.381), size=(N_POINTS, 2))
    t_value = median_seconds(lambda: ellipse.value(points), repeat=25)  # type: ignore[attr-defined]
    t_copy = median_seconds(lambda: np.copy(points), repeat=25)
    ratio = t_value / t_copy
    report(
        "Ellipse.value, 1e6 2-D points",
        f"{t_value * 1e3:.2f} ms",
        f"{ratio:.2f}x numpy.copy of the (N, 2) array ({t_copy * 1e3:.2f} ms)",
        "<= 1.5x (never > 3x)",
        ratio <= 1.5,
    )
    sample = points[:20_000]
    start = time.perf_counter()
    naive_value(ellipse, sample)
    t_naive = (time.perf_counter() - start) * N_POINTS / sample.shape[0]
    report(
        "  vs naive per-point Python loop",
        f"{t_naive / t_value:.0f}x faster",
        f"loop extrapolated to 1e6 points: {t_naive:.2f} s (from {sample.shape[0]} points)",
    )


BUSY_LOOP = "while True: pass"


def bench_under_load(ellipse: object, repeat: int = 81) -> None:
    """Ellipse.value on 1e6 points with 0, 1 and 2 other CPU-bound processes: the kernel as
    shipped (threads up to the free cores), numba's whole pool regardless of load (what it
    did before), and one thread, each against a numpy.copy in the same conditions. The four
    are timed in turn, call by call and in a rotating order, so that the load's drift and
    what the call before left in the caches fall on all of them alike."""
    if not have_jit():
        return
    import numba

    from cobench.socialforce import _kernels

    rng = np.random.default_rng(0)
    points = rng.uniform((-0.915, -0.381), (0.915, 0.381), size=(N_POINTS, 2))
    shipped = _kernels.free_cores
    pool = numba.get_num_threads()

    def value() -> None:
        ellipse.value(points)  # type: ignore[attr-defined]

    def whole_pool() -> None:
        _kernels.free_cores = lambda: None  # type: ignore[assignment]
        try:
            value()
        finally:
            _kernels.free_cores = shipped

    def one_thread() -> None:
        numba.set_num_threads(1)
        try:
            value()
        finally:
            numba.set_num_threads(pool)

    variants = {"copy": lambda: np.copy(points), "shipped": value, "pool": whole_pool}
    variants["one"] = one_thread
    for busy in (0, 1, 2):
        others = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP]) for _ in range(busy)]
        samples: dict[str, list[float]] = {name: [] for name in variants}
        try:
            time.sleep(0.5)  # the busy processes running, the load estimate caught up
            order = list(variants.items())
            for run in range(repeat + 3):
                for name, call in order[run % 4 :] + order[: run % 4]:  # none always first
                    start = time.perf_counter()
                    call()
                    if run >= 3:
                        samples[name].append(time.perf_counter() - start)
        finally:
            for other in others:
                other.kill()
                other.wait()
        t = {name: statistics.median(values) for name, values in samples.items()}
        ratio, single = t["shipped"] / t["copy"], t["one"] / t["copy"]
        target = "<= 0.7x copy" if busy == 0 else "<= 1.1x one thread"
        report(
            f"  under {busy} busy process(es)",
            f"{ratio:.2f}x copy",
            f"whole pool {t['pool'] / t['copy']:.2f}x, one thread {single:.2f}x "
            f"(copy {t['copy'] * 1e3:.2f} ms)",
            target,
            ratio <= 0.7 if busy == 0 else ratio <= 1.1 * single,
        )


def bench_rasterize(ellipse: object) -> None:
    resolution = 0.001
    shape = (round(TABLE[1] / resolution), round(TABLE[0] / resolution))
    origin = (-TABLE[0] / 2, -TABLE[1] / 2)
    t_raster = median_seconds(
        lambda: ellipse.rasterize(origin, resolution, shape),  # type: ignore[attr-defined]
        repeat=50,
    )
    ys = origin[1] + (np.arange(shape[0]) + 0.5) * resolution
    xs = origin[0] + (np.arange(shape[1]) + 0.5) * resolution
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    t_dense = median_seconds(lambda: ellipse.value(grid), repeat=10)  # type: ignore[attr-defined]
    report(
        f"rasterize, 1 mm grid {shape[1]}x{shape[0]} (table)",
        f"{t_raster * 1e3:.3f} ms",
        f"{t_dense / t_raster:.1f}x faster than value() at every cell ({t_dense * 1e3:.2f} ms)",
        "<= 1 ms",
        t_raster <= 1e-3,
    )


def bench_streaming() -> None:
    rng = np.random.default_rng(1)
    n = 6_000
    times = np.arange(n) / 30.0
    positions = np.stack([0.3 * np.sin(times), 0.2 * np.cos(0.7 * times)], axis=1)
    positions += rng.normal(0.0, 0.003, positions.shape)

    def stream() -> None:
        estimator = SocialForceEstimator()
        for t, p in zip(times.tolist(), positions, strict=True):
            estimator.add(t, p)
            estimator.ellipse()

    per_sample = median_seconds(stream, repeat=5, warmup=1) / n

    def recompute_from_scratch() -> None:
        for k in range(23, n):
            window = positions[k - 23 : k]
            np.linalg.eigh(np.cov(window, rowvar=False))

    baseline = median_seconds(recompute_from_scratch, repeat=3, warmup=1) / (n - 23)
    report(
        "streaming add + ellipse, 30 Hz",
        f"{per_sample * 1e6:.1f} us",
        f"per sample; {per_sample / baseline:.2f}x np.cov+np.linalg.eigh of the window alone"
        f" ({baseline * 1e6:.1f} us)",
        "<= 50 us",
        per_sample <= 50e-6,
    )


def main() -> None:
    print(f"social force benchmarks (compiled kernels: {'numba' if have_jit() else 'absent'})")
    ellipse = hand_ellipse()
    bench_value(ellipse)
    bench_under_load(ellipse)
    bench_rasterize(ellipse)
    bench_streaming()


if __name__ == "__main__":
    main()
