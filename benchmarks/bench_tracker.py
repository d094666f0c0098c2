"""Hand tracker: per-frame latency at 640x480, and frame → social force end to end.

Clouds are captured from the simulated Kinect beforehand (a hand reaching across the table),
so the tracker's figure is the tracker alone. Baselines measured in the same run on the same
clouds: a plain numpy RGB→HSV conversion of the cloud's colours (the first thing any colour
segmentation does) and ``np.copy`` of the cloud (touching its memory once).

End to end: capture → ``HandTrackerNode`` → ``/hand/position`` → ``SocialForceNode`` →
``/social_force/human`` over ``InProcessBus``, timed from the start of the capture and from the
moment the cloud is ready, to the social force message arriving at a subscriber.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_tracker.py``.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from _harness import median_seconds, report
from cobench.perception import HandTracker, TrackerParams
from cobench.runtime import InProcessBus
from cobench.runtime.nodes import HandTrackerNode, SocialForceNode
from cobench.scene import layout
from cobench.sim import PointCloud
from cobench.sim.workbench import Workbench

FRAMES = 45
FRAME_PERIOD = 1 / 30


def hand_at(k: int) -> tuple[float, float, float]:
    """A reach from the near left to the far right and back, over FRAMES frames."""
    s = 0.5 - 0.5 * np.cos(2 * np.pi * k / FRAMES)
    return (-0.5 + 1.0 * s, -0.25 + 0.4 * s, 0.12 - 0.05 * s)


def capture(bench: Workbench) -> list[PointCloud]:
    bench.reset(0)
    camera = bench.camera()
    clouds: list[PointCloud] = []
    for k in range(FRAMES):
        bench.set_hand(hand_at(k))
        bench.step(FRAME_PERIOD)
        clouds.append(camera.capture())
    return clouds


def numpy_hsv(rgb: np.ndarray) -> np.ndarray:
    """RGB (N, 3) uint8 → HSV (N, 3) float32, vectorised numpy: the baseline."""
    f = rgb.astype(np.float32) / 255.0
    top = f.max(axis=1)
    delta = top - f.min(axis=1)
    safe = np.where(delta > 0, delta, 1.0)
    r, g, b = f[:, 0], f[:, 1], f[:, 2]
    hue = np.where(
        top == r, ((g - b) / safe) % 6.0, np.where(top == g, (b - r) / safe + 2, (r - g) / safe + 4)
    )
    saturation = np.where(top > 0, delta / np.where(top > 0, top, 1.0), 0.0)
    return np.stack([60.0 * hue, saturation, top], axis=1)


def tracker_times(clouds: list[PointCloud], passes: int = 4) -> list[float]:
    """Seconds per ``update`` over every cloud, ``passes`` times (a fresh track each pass)."""
    params = TrackerParams(viewpoint=layout.KINECT_POSITION)
    HandTracker(params).update(clouds[0])  # compile / load the kernels
    samples = []
    for _ in range(passes):
        tracker = HandTracker(params)
        for cloud in clouds:
            start = time.perf_counter()
            tracker.update(cloud)
            samples.append(time.perf_counter() - start)
    return samples


def end_to_end(bench: Workbench, frames: int = 60) -> tuple[list[float], list[float]]:
    """Seconds from capture start, and from cloud ready, to the social force's arrival."""
    bench.reset(0)
    bus = InProcessBus()
    tracker_node = HandTrackerNode(
        bus, HandTracker(TrackerParams(viewpoint=layout.KINECT_POSITION))
    )
    SocialForceNode(bus, "human")
    arrived: list[float] = []
    bus.subscribe("/social_force/human", lambda _: arrived.append(time.perf_counter()))
    camera = bench.camera()
    from_capture, from_cloud = [], []
    for k in range(frames):
        bench.set_hand(hand_at(k % FRAMES))
        bench.step(FRAME_PERIOD)
        arrived.clear()
        start = time.perf_counter()
        cloud = camera.capture()
        ready = time.perf_counter()
        tracker_node.on_cloud(cloud)
        if arrived:
            from_capture.append(arrived[0] - start)
            from_cloud.append(arrived[0] - ready)
    bus.close()
    return from_capture, from_cloud


def percentile(samples: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(samples), q))


def main() -> None:
    bench = Workbench(seed=0)
    width, height = layout.KINECT_RESOLUTION
    print(f"hand tracker benchmarks ({width}x{height} clouds from the simulated Kinect)")
    clouds = capture(bench)
    points = statistics.median(len(c) for c in clouds)
    samples = tracker_times(clouds)
    median = statistics.median(samples)
    cloud = clouds[len(clouds) // 2]
    hsv = median_seconds(lambda: numpy_hsv(cloud.rgb), repeat=15)
    copy = median_seconds(lambda: (np.copy(cloud.xyz), np.copy(cloud.rgb)), repeat=30)
    report(
        "tracker update, median per frame",
        f"{median * 1e3:.2f} ms",
        f"p99 {percentile(samples, 99) * 1e3:.2f} ms; {median / hsv:.2f}x a numpy RGB→HSV of "
        f"the cloud ({hsv * 1e3:.2f} ms), {median / copy:.1f}x np.copy ({copy * 1e3:.2f} ms); "
        f"{points:.0f} points",
        "<= 10 ms",
        median <= 0.010,
    )
    from_capture, from_cloud = end_to_end(bench)
    report(
        "frame → social force (in-process), p50",
        f"{percentile(from_cloud, 50) * 1e3:.2f} ms",
        f"p99 {percentile(from_cloud, 99) * 1e3:.2f} ms, from the cloud ready to the force "
        "message received",
    )
    report(
        "capture → social force (in-process), p50",
        f"{percentile(from_capture, 50) * 1e3:.2f} ms",
        f"p99 {percentile(from_capture, 99) * 1e3:.2f} ms, including the render and "
        "back-projection",
    )
    bench.close()


if __name__ == "__main__":
    main()
