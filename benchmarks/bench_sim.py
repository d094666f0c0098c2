"""Simulated workbench: real-time factor with both arms moving, and RGB-D capture rate.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_sim.py``.
"""

from __future__ import annotations

import time

import numpy as np

from _harness import median_seconds, report
from cobench.scene import layout
from cobench.sim.workbench import Workbench

SIM_SECONDS = 10.0
POSES = (
    np.array([2.9496, 1.2, -1.8, 1.8, 2.92]),
    np.array([2.2, 0.9, -1.2, 2.4, 1.5]),
)


def moving_arms(bench: Workbench) -> float:
    """Wall seconds to simulate ``SIM_SECONDS`` with both arms sweeping between two poses."""
    bench.reset(0)
    start = time.perf_counter()
    k = 0
    while bench.time < SIM_SECONDS:
        for name in layout.ARM_NAMES:
            arm = bench.arm(name)
            if not arm.is_moving():
                arm.command_joints(POSES[k % 2], 1.0)
                k += 1
        bench.step(0.05)
    return time.perf_counter() - start


def raw_steps(bench: Workbench, steps: int) -> float:
    """Wall seconds of bare ``mj_step`` calls on the same model: the simulator's own cost."""
    bench.reset(0)
    start = time.perf_counter()
    for _ in range(steps):
        bench.mujoco.mj_step(bench.model, bench.data)
    return time.perf_counter() - start


def main() -> None:
    bench = Workbench(seed=0)
    print(f"simulated workbench benchmarks (MuJoCo {bench.mujoco.__version__})")
    wall = min(moving_arms(bench) for _ in range(3))
    steps = round(SIM_SECONDS / bench.model.opt.timestep)
    raw = min(raw_steps(bench, steps) for _ in range(3))
    rtf = SIM_SECONDS / wall
    report(
        "real-time factor, both arms moving",
        f"{rtf:.1f}x",
        f"{wall / raw:.2f}x the bare mj_step loop ({SIM_SECONDS / raw:.0f}x real time)",
        ">= 20x",
        rtf >= 20,
    )
    camera = bench.camera()
    camera.capture()
    capture = median_seconds(camera.capture, repeat=30)
    render = median_seconds(camera._render, repeat=30)
    report(
        f"RGB-D capture + point cloud, {layout.KINECT_RESOLUTION[0]}x{layout.KINECT_RESOLUTION[1]}",
        f"{1 / capture:.1f} fps",
        f"{capture * 1e3:.1f} ms a frame; {capture / render:.2f}x rendering alone "
        f"({render * 1e3:.1f} ms)",
        ">= 30 fps",
        1 / capture >= 30,
    )
    bench.close()


if __name__ == "__main__":
    main()
