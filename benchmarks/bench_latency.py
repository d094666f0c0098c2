"""Hand sample -> planner ABORT across processes over Zenoh on loopback: p50 and p99.

Three processes besides this one: the task tree manager (``cobench node taskmanager``), a
planner node in peer mode holding ``join_bases`` (``cobench node planner --mode peer --role
join_bases``) and a trivial echo. Through a ``TaskTreeClient`` the robot claims ``join_bases``
and starts ``locate_blue``. Each trial then publishes a hand trajectory at 30 Hz from the human's
side of the table into ``locate_blue``'s keyframe region, and times the first sample that makes
the planner decide ABORT (the decision names its sample by ``t``) from its publication to the
decision's arrival. The baseline, from the same run and the same Zenoh setup: the round trip of
a payload through the echo process (subscribe, publish back), at the same rate.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_latency.py``.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from _harness import report
from cobench.runtime.bus import ServiceUnavailableError
from cobench.runtime.codec import encode
from cobench.runtime.nodes.messages import HandPosition, Header, Point, Time
from cobench.runtime.nodes.planner import LayoutWorld, construction_keyframes
from cobench.runtime.tasktree import TaskTreeClient
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions
from cobench.tasks import load_task

TRIALS = 30
PINGS = 150
RATE = 30.0
"""Hand samples (and pings) a second."""
TARGET_P99 = 0.020
NODE = [sys.executable, "-m", "cobench", "node"]
START = (0.0, -0.33)
"""Where each trial's hand starts: the human's side of the table."""

ECHO = r"""
import sys
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions
bus = ZenohBus(ZenohOptions(listen=("tcp/127.0.0.1:0",), connect=(sys.argv[1],)))
bus.subscribe("/bench/ping", lambda payload: bus.publish("/bench/pong", payload, lossy=True))
print("echo ready", flush=True)
sys.stdin.read()
bus.close()
"""


def free_endpoint() -> str:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{probe.getsockname()[1]}"


def start(
    argv: list[str], log: Path, ready: str, *, stdin: bool = False
) -> subprocess.Popen[bytes]:
    with log.open("wb") as handle:
        process = subprocess.Popen(
            argv,
            stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
            stdout=handle,
            stderr=subprocess.STDOUT,
        )
    end = time.monotonic() + 60
    while ready not in log.read_text(errors="replace"):
        if process.poll() is not None or time.monotonic() > end:
            process.kill()
            raise RuntimeError(f"{argv[2:5]} did not start: {log.read_text(errors='replace')}")
        time.sleep(0.02)
    return process


def hand(t: float, x: float, y: float) -> bytes:
    return encode(HandPosition(Header(Time.from_seconds(t)), Point(x, y, 0.1), 1.0, False))


def percentiles(samples: list[float]) -> tuple[float, float]:
    return float(np.percentile(samples, 50)), float(np.percentile(samples, 99))


class Timed:
    """Messages of one topic with their arrival times."""

    def __init__(self, bus: ZenohBus, topic: str, parse: bool = True) -> None:
        self.items: list[tuple[float, Any]] = []
        self.changed = threading.Condition()
        self.parse = parse
        bus.subscribe(topic, self._on)

    def _on(self, payload: bytes) -> None:
        arrived = time.perf_counter()
        item = json.loads(payload) if self.parse else payload
        with self.changed:
            self.items.append((arrived, item))
            self.changed.notify_all()


def pace(k: int, origin: float) -> None:
    time.sleep(max(0.0, origin + k / RATE - time.perf_counter()))


def echo_round_trips(bus: ZenohBus) -> list[float]:
    pongs = Timed(bus, "/bench/pong", parse=False)
    for _ in range(20):  # until the echo's subscription is linked
        bus.publish("/bench/ping", b"warm-up", lossy=True)
        time.sleep(0.05)
        if pongs.items:
            break
    sent: dict[bytes, float] = {}
    origin = time.perf_counter()
    for k in range(PINGS):
        payload = json.dumps({"k": k, "pad": "x" * 100}).encode()
        sent[payload] = time.perf_counter()
        bus.publish("/bench/ping", payload, lossy=True)
        pace(k + 1, origin)
    time.sleep(0.2)
    return [arrived - sent[p] for arrived, p in pongs.items if p in sent]


def abort_latencies(bus: ZenohBus) -> tuple[list[float], int]:
    decisions = Timed(bus, "/planner/decision")
    goal = construction_keyframes(load_task("construction").snapshot())(LayoutWorld().positions)
    gx, gy = (float(v) for v in goal["locate_blue"].mean(axis=0))
    # until the planner decides on our samples and sees the robot executing locate_blue
    for k in range(300):
        bus.publish("/hand/position", hand(10.0 + k / RATE, *START), lossy=True)
        time.sleep(1 / RATE)
        if any(d["action"] == "continue" for _, d in decisions.items):
            break
    else:
        raise RuntimeError(f"the planner never decided 'continue': {decisions.items[-1:]}")
    latencies: list[float] = []
    missed = 0
    for trial in range(TRIALS):
        base = 100.0 + 10.0 * trial  # a jump in stamps: the last trial's window is empty
        published: dict[float, float] = {}
        seen = len(decisions.items)
        origin = time.perf_counter()
        steps = 4 + 20
        found = None
        for k in range(steps):
            s = min(1.0, max(0.0, (k - 4) / 15))
            x, y = START[0] + s * (gx - START[0]), START[1] + s * (gy - START[1])
            t = round(base + k / RATE, 6)
            published[t] = time.perf_counter()
            bus.publish("/hand/position", hand(t, x, y), lossy=True)
            pace(k + 1, origin)
            found = next(
                (
                    (arrived, d)
                    for arrived, d in decisions.items[seen:]
                    if d["action"] == "abort" and round(d["t"], 6) in published
                ),
                None,
            )
            if found is not None:
                break
        if found is None:
            missed += 1
            continue
        arrived, decision = found
        latencies.append(arrived - published[round(decision["t"], 6)])
        for k in range(4):  # the hand goes back before the next trial
            bus.publish("/hand/position", hand(base + 5.0 + k / RATE, *START), lossy=True)
            time.sleep(1 / RATE)
    return latencies, missed


def main() -> int:
    children: list[subprocess.Popen[bytes]] = []
    with tempfile.TemporaryDirectory(prefix="cobench-bench-latency-") as tmp:
        root = Path(tmp)
        endpoint = free_endpoint()
        try:
            children.append(
                start(
                    [*NODE, "taskmanager", "--db", str(root / "t.db"), "--listen", endpoint],
                    root / "manager.log",
                    "task tree manager:",
                )
            )
            children.append(
                start(
                    [sys.executable, "-c", ECHO, endpoint],
                    root / "echo.log",
                    "echo ready",
                    stdin=True,
                )
            )
            children.append(
                start(
                    [
                        *NODE,
                        "planner",
                        "--mode",
                        "peer",
                        "--role",
                        "join_bases",
                        "--connect",
                        endpoint,
                    ],
                    root / "planner.log",
                    "planner node ready",
                )
            )
            with ZenohBus(ZenohOptions(connect=(endpoint,))) as bus:
                client = TaskTreeClient(bus, timeout=5.0)
                for _ in range(100):
                    try:
                        client.snapshot()
                        break
                    except ServiceUnavailableError:
                        time.sleep(0.05)
                client.claim("join_bases", "robot")
                client.start("locate_blue", "robot")
                echo = echo_round_trips(bus)
                aborts, missed = abort_latencies(bus)
        finally:
            for process in children:
                if process.stdin is not None:
                    process.stdin.close()
                process.terminate()
            for process in children:
                try:
                    process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(timeout=10)
    if len(echo) < PINGS // 2 or not aborts:
        print(f"too few measurements: {len(echo)} echoes, {len(aborts)} aborts", file=sys.stderr)
        return 1
    e50, e99 = percentiles(echo)
    a50, a99 = percentiles(aborts)
    report(
        "Zenoh echo round trip (baseline)",
        f"{e50 * 1e3:.2f} ms",
        f"p50; p99 {e99 * 1e3:.2f} ms over {len(echo)} round trips at {RATE:g} Hz",
    )
    report(
        "hand sample -> planner ABORT, p50",
        f"{a50 * 1e3:.2f} ms",
        f"{a50 / e50:.1f}x the echo's p50 ({len(aborts)} trials, {missed} without an abort)",
    )
    report(
        "hand sample -> planner ABORT, p99",
        f"{a99 * 1e3:.2f} ms",
        f"{a99 / e99:.1f}x the echo's p99",
        target=f"<= {TARGET_P99 * 1e3:.0f} ms",
        ok=a99 <= TARGET_P99 and missed == 0,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
