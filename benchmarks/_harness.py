"""Small timing helpers shared by the benchmark scripts (run by ``make bench``).

Benchmarks print ratios against a baseline measured in the same run, on the same data, so a
figure means the same thing on a slow or a busy machine.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def median_seconds(fn: Callable[[], object], repeat: int = 15, warmup: int = 2) -> float:
    """Median wall time of ``fn()`` over ``repeat`` runs, after ``warmup`` untimed runs."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def report(name: str, value: str, detail: str, target: str = "", ok: bool | None = None) -> None:
    """One aligned line: what was measured, the figure, against what, and the target."""
    verdict = "" if ok is None else ("  [meets target]" if ok else "  [MISSES target]")
    suffix = f"  target {target}" if target else ""
    print(f"{name:<44} {value:>14}   {detail}{suffix}{verdict}")
