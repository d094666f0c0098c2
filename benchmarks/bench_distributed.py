"""A distributed episode: the fig5 episode with each node its own process, against the
same episode in one process.

``cobench run fig5 --distributed`` starts four processes (task tree manager, social force
node, executive, simulator) on a Zenoh bus on loopback and steps the executive in lockstep
every 10 ms tick. The baseline, measured in the same run, is the embedded episode. The figures
are the distributed episode's real-time factor, its cost against the embedded one, and the
wall time from start to the printed result, process start-up included. A real-time factor of
at least 1 is what a live distributed demo needs (the target); experiments run embedded.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_distributed.py``.
"""

from __future__ import annotations

import io
import json
import time

from _harness import report
from cobench.scenarios import ScenarioConfig, run_scenario
from cobench.scenarios.distributed import run_distributed


def main() -> None:
    config = ScenarioConfig("fig5", seed=0)
    run_scenario(config)  # warm the caches (numba, skill files)
    start = time.perf_counter()
    embedded = run_scenario(config).to_dict()
    embedded_wall = time.perf_counter() - start

    start = time.perf_counter()
    out = run_distributed(config, log=io.StringIO())
    total = time.perf_counter() - start
    out.pop("processes")
    same = json.dumps(out) == json.dumps(embedded)
    sim_time = float(embedded["sim_time"])
    factor = sim_time / total
    report(
        "fig5 distributed, real-time factor",
        f"{factor:.1f}x",
        f"{sim_time:.1f} sim s in {total:.2f} s with 4 processes (start-up included); "
        f"embedded {sim_time / embedded_wall:.1f}x, so distributed costs "
        f"{total / embedded_wall:.2f}x; same JSON as embedded: {same}",
        ">= 1x",
        factor >= 1.0 and same,
    )


if __name__ == "__main__":
    main()
