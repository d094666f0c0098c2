"""Hand sensing in the loop: what a simulated second costs with the tracker, its model, or none.

The loop is an episode's physical part: the workbench stepping at 10 ms with a scripted human
reaching over the table (and both arms moving), and, every tick, the hand sensor polled as an
episode polls it (``cobench.scenarios.hand_sensing``). The baseline, measured in the same run,
is that loop with no sensing; the tracker sensor renders the 640x480 Kinect and tracks every
frame, the model sensor adds its fitted error to the true hand. For scale, a whole fig5
episode (simulator, human, social force, planner, task tree), also measured in this run,
gives the cost of a simulated second of an experiment as it is today.

The target: the model sensor adds at most a tenth of what a fig5 episode costs on its own,
so it can stand in for the tracker in experiments at next to no price. The tracker sensor has
no target: its figure says what putting the real tracker in an episode costs.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_hand_in_loop.py``.
"""

from __future__ import annotations

import time

import numpy as np

from _harness import report
from cobench.scenarios import ScenarioConfig, run_scenario
from cobench.scenarios.hand_sensing import HandSensor, HandSource, hand_sensor
from cobench.scene import layout
from cobench.sim.human import HumanScript, SimulatedHuman
from cobench.sim.workbench import Workbench

TICK = 0.01
SIM_TIME = 4.0
"""Simulated seconds per measurement."""

REPEATS = 3
"""Each variant is measured this many times, interleaved with the others; the fastest counts
(the dev machine's two cores are shared)."""

SCRIPT = {
    "actions": [
        {"action": "reach", "target": [0.45, -0.1, 0.15], "duration": 1.0},
        {"action": "reach", "target": [-0.5, 0.12, 0.12], "duration": 1.3},
        {"action": "point", "target": [-0.1, 0.02], "duration": 0.8},
        {"action": "reach", "target": list(layout.HAND_START), "duration": 0.9},
    ]
}

VARIANTS: tuple[tuple[str, HandSource | None, float], ...] = (
    ("no sensing", None, 0.0),
    ("model sensor, 15 Hz", HandSource.MODEL, 15.0),
    ("model sensor, 30 Hz", HandSource.MODEL, 30.0),
    ("tracker sensor, 15 Hz", HandSource.TRACKER, 15.0),
    ("tracker sensor, 30 Hz", HandSource.TRACKER, 30.0),
)


def loop_seconds(source: HandSource | None, rate: float) -> tuple[float, int]:
    """Wall seconds of ``SIM_TIME`` simulated seconds of the loop, and the samples delivered."""
    bench = Workbench(seed=0)
    script = HumanScript.from_dict(SCRIPT)
    rng = np.random.default_rng(0)
    human = SimulatedHuman(bench, script, rng)
    sensor: HandSensor | None = None
    if source is not None:
        sensor = hand_sensor(source, bench, np.random.default_rng(1), rate=rate)
        sensor.poll(bench.time)  # the GL context and the kernels load once an episode
    rest = np.array(layout.REST_POSE)
    targets = [rest + np.array([0.6, 0.6, -0.6, 0.6, 0.3]), rest]
    samples, k = 0, 0
    end = bench.time + SIM_TIME
    start = time.perf_counter()
    while bench.time < end:
        if human.finished:
            human = SimulatedHuman(bench, script, rng)
        if not any(bench.arm(arm).is_moving() for arm in layout.ARM_NAMES):
            for arm in layout.ARM_NAMES:
                bench.arm(arm).command_joints(targets[k % 2], 2.0)
            k += 1
        human.update()
        bench.step(TICK)
        if sensor is not None:
            samples += len(sensor.poll(bench.time))
    elapsed = time.perf_counter() - start
    if sensor is not None:
        sensor.close()
    bench.close()
    return elapsed, samples


def episode_seconds_per_sim_second() -> float:
    """Wall seconds per simulated second of a whole fig5 episode."""
    run_scenario(ScenarioConfig("fig5", seed=0))  # warm the caches (numba, skill files)
    start = time.perf_counter()
    result = run_scenario(ScenarioConfig("fig5", seed=0))
    return (time.perf_counter() - start) / result.sim_time


def main() -> None:
    print(
        f"hand sensing in the loop ({SIM_TIME:.0f} simulated s, 10 ms ticks, fastest of {REPEATS})"
    )
    for source, rate in ((HandSource.TRACKER, 30.0), (HandSource.MODEL, 30.0)):
        loop_seconds(source, rate)  # warm: numba kernels, the shipped fit, the GL driver
    runs: dict[str, list[tuple[float, int]]] = {name: [] for name, _, _ in VARIANTS}
    for _ in range(REPEATS):
        for name, source, rate in VARIANTS:
            runs[name].append(loop_seconds(source, rate))
    measured = {name: min(times) for name, times in runs.items()}
    episode = episode_seconds_per_sim_second()
    base = measured["no sensing"][0]
    for name, (wall, samples) in measured.items():
        added = (wall - base) / SIM_TIME  # wall seconds the sensing adds a simulated second
        if name == "no sensing":
            detail = f"baseline; a fig5 episode costs {episode * 1e3:.0f} ms a sim s"
        else:
            detail = (
                f"{wall / base:.2f}x no sensing; adds {added * 1e3:.1f} ms a sim s = "
                f"{added / episode:.2f}x a fig5 episode's own cost; {samples} samples"
            )
        ok = added / episode <= 0.10 if name.startswith("model") else None
        report(
            f"{name}, per simulated second",
            f"{wall / SIM_TIME * 1e3:.1f} ms",
            detail,
            "adds <= 0.10x an episode" if ok is not None else "",
            ok,
        )


if __name__ == "__main__":
    main()
