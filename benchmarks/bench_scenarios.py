"""Scenario episodes: how fast a whole fig5 episode runs, against the bare simulator.

An episode is the workbench stepping at 10 ms plus, every tick, the scripted human, hand
sampling and social force, the separation measurement, and the cooperative executive (a
planner decision every 50 ms, task tree requests through the manager). The baseline,
measured in the same run, is the bare workbench stepping the same simulated time with both
arms moving. The figure is the episode's real-time factor and its cost relative to the bare
simulator; the target keeps experiments practical: an episode at least 5x faster than real
time on one core.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_scenarios.py``.
"""

from __future__ import annotations

import time

import numpy as np

from _harness import report
from cobench.scenarios import ScenarioConfig, run_scenario
from cobench.scene import layout
from cobench.sim.workbench import Workbench


def bare_seconds(sim_time: float) -> float:
    """Wall seconds for the bare workbench to step ``sim_time`` with both arms moving."""
    bench = Workbench(seed=0)
    rest = np.array(layout.REST_POSE)
    targets = [rest + np.array([0.6, 0.6, -0.6, 0.6, 0.3]), rest]
    start = time.perf_counter()
    k = 0
    while bench.time < sim_time:
        if not any(bench.arm(arm).is_moving() for arm in layout.ARM_NAMES):
            for arm in layout.ARM_NAMES:
                bench.arm(arm).command_joints(targets[k % 2], 2.0)
            k += 1
        bench.step(0.01)
    elapsed = time.perf_counter() - start
    bench.close()
    return elapsed


def main() -> None:
    run_scenario(ScenarioConfig("fig5", seed=0))  # warm the caches (numba, skill files)
    start = time.perf_counter()
    result = run_scenario(ScenarioConfig("fig5", seed=0))
    wall = time.perf_counter() - start
    bare = bare_seconds(result.sim_time)
    factor = result.sim_time / wall
    report(
        "fig5 episode real-time factor",
        f"{factor:.1f}x",
        f"{result.sim_time:.1f} sim s in {wall:.2f} s; bare simulator "
        f"{result.sim_time / bare:.1f}x (the episode costs {wall / bare:.2f}x its stepping)",
        ">= 5x",
        factor >= 5.0,
    )


if __name__ == "__main__":
    main()
