"""``/emergency_stop`` on the bus -> every arm stopped: p50 and p99, over Zenoh on loopback.

The simulated row: the arm owner is the simulated workbench with its two arms, stepped in real
time at the episode's control period (10 ms) by a loop that obeys an ``EStopLatch`` through
``ArmHold`` before every physics step (what every episode does), with the owner's
``EmergencyStopNode`` on a Zenoh session of its own listening on loopback. Each trial sets
both arms off on a long motion, publishes ``{"data": true}`` on ``/emergency_stop`` from a
second Zenoh session, and times until every arm is stopped (its command state holding: not
commanded), then releases it by name (``/emergency_stop/release``) and waits until the
owner has let go. The baseline, in the same run and the same Zenoh setup: the one-way
delivery of the same payload from the publishing session to a subscriber on the owner's.
The stop's time is that delivery plus at most one control period of the owner's loop.

The two rows over ROS: the simulated ROS arms of ``cobench node sim-arm --ros`` (stepped
in real time, behind the project's rosbridge gateway), set moving by ``RosArmController``\\ s
over roslibpy, and stopped

- by the driver's own stop: ``{"data": true}`` published on its ``/emergency_stop`` by a
  rosbridge client, timed until both arms' command states hold (the driver applies it at its
  next 10 ms step); its baseline is the same message's delivery from the client to the
  driver's bus, in the same run;
- by the executive's side: its latch engaged in this process, which the
  ``RosArmController``\\ s obey (each sends the stop, an empty trajectory, the moment it
  engages), timed until the driver holds both arms.

Fails (exit 1) if a row's p99 is 50 ms or more, or a trial's arms never stopped.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_estop.py``.
"""

from __future__ import annotations

import logging
import math
import queue
import socket
import sys
import threading
import time
from collections.abc import Callable, Mapping

import numpy as np

from _harness import report
from cobench.robot.controller import ArmController
from cobench.robot.estop import ArmHold, EStopLatch
from cobench.runtime.executive.emergency import (
    RELEASE_TOPIC,
    STOP_TOPIC,
    EmergencyStopNode,
    release_payload,
    stop_payload,
)
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions
from cobench.scene import layout
from cobench.sim.arm import SimArmController
from cobench.sim.workbench import Workbench

TRIALS = 200
PINGS = 200
TICK = 0.01
"""The owner's control period (s), the episode's."""
TARGET_P99 = 0.050
TIMEOUT = 1.0
"""Seconds a trial waits for every arm to stop (or the stop to be released)."""
PING_TOPIC = "/bench/estop/ping"


def stop_latencies(
    arms: Mapping[str, ArmController],
    *,
    engage: Callable[[], None],
    release: Callable[[], None],
    released: Callable[[], bool],
    set_moving: Callable[[int], None],
    is_stopped: Callable[[str, ArmController], bool],
    trials: int = TRIALS,
    timeout: float = TIMEOUT,
) -> list[float]:
    """Seconds from ``engage()`` until ``is_stopped`` holds for every arm, per trial
    (``math.inf`` for a trial whose arms did not all stop within ``timeout``).

    Before each trial ``set_moving(trial)`` sets every arm off on a motion (and returns once
    none is stopped); after it, ``release()`` releases the stop and the next trial waits for
    ``released()``. ``is_stopped`` is polled from this thread."""
    rng = np.random.default_rng(0)
    latencies: list[float] = []
    for trial in range(trials):
        set_moving(trial)
        time.sleep(float(rng.uniform(0.0, TICK)))  # anywhere in the owner's period
        start = time.perf_counter()
        engage()
        deadline = start + timeout
        while not all(is_stopped(name, arm) for name, arm in arms.items()):
            if time.perf_counter() > deadline:
                latencies.append(math.inf)
                break
            time.sleep(0.0002)
        else:
            latencies.append(time.perf_counter() - start)
        release()
        _wait(released, timeout, "the stop to be released")
    return latencies


def _wait(condition: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.perf_counter() + timeout
    while not condition():
        if time.perf_counter() > deadline:
            raise RuntimeError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.0005)


def report_row(name: str, latencies: list[float], baseline: list[float]) -> bool:
    """Print a row's p50 and p99 against the baseline's; whether it meets the target.
    ``name`` says what was timed (``stop -> simulated arms stopped``)."""
    stopped = [value for value in latencies if math.isfinite(value)]
    missed = len(latencies) - len(stopped)
    if not stopped:
        report(name, "never", f"{missed} trials", ok=False)
        return False
    b50, b99 = np.percentile(baseline, [50, 99])
    p50, p99 = np.percentile(stopped, [50, 99])
    report(
        f"{name}, p50",
        f"{p50 * 1e3:.2f} ms",
        f"{p50 / b50:.1f}x the delivery's p50 ({len(stopped)} trials)",
    )
    ok = bool(p99 < TARGET_P99) and missed == 0
    report(
        f"{name}, p99",
        f"{p99 * 1e3:.2f} ms",
        f"{p99 / b99:.1f}x the delivery's p99; {missed} trials never stopped",
        target=f"< {TARGET_P99 * 1e3:.0f} ms",
        ok=ok,
    )
    return ok


class SimulatedOwner:
    """The workbench's arms stepped in real time under the stop (see the module doc)."""

    def __init__(self, bus: ZenohBus) -> None:
        self.bench = Workbench(seed=0)
        self.arms: dict[str, SimArmController] = {
            name: self.bench.arm(name) for name in layout.ARM_NAMES
        }
        self.latch = EStopLatch()
        self.hold = ArmHold(self.latch, self.arms)
        self.node = EmergencyStopNode(bus, self.latch, owner="bench", watch_heartbeat=False)
        self.commands: queue.Queue[Callable[[], None]] = queue.Queue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="owner", daemon=True)

    def start(self) -> SimulatedOwner:
        self.node.start()
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.node.close()
        self.bench.close()

    def _loop(self) -> None:
        deadline = time.perf_counter()
        while not self._stop.is_set():
            while not self.commands.empty():
                self.commands.get()()
            self.hold.apply()
            self.bench.step(TICK)
            deadline += TICK
            time.sleep(max(0.0, deadline - time.perf_counter()))

    def set_moving(self, trial: int) -> None:
        """Both arms off on a 5 s motion (to one of two poses, by turns), from the loop."""
        rest = np.asarray(layout.REST_POSE, dtype=np.float64)
        target = rest + (0.4 if trial % 2 == 0 else 0.1) * np.array([0.5, 1.0, -1.0, 1.0, 0.5])

        def command() -> None:
            for arm in self.arms.values():
                arm.command_joints(target, 5.0)

        self.commands.put(command)
        _wait(lambda: all(arm.is_commanded() for arm in self.arms.values()), TIMEOUT, "motion")

    def released(self) -> bool:
        return not self.latch.engaged and not self.hold.holding


def delivery(owner: ZenohBus, publisher: ZenohBus) -> list[float]:
    """One-way delivery times of the stop's payload from ``publisher`` to ``owner``."""
    arrived: dict[int, float] = {}
    sent: dict[int, float] = {}

    def on_ping(payload: bytes) -> None:
        arrived[int(payload.split(b" ", 1)[0])] = time.perf_counter()

    owner.subscribe(PING_TOPIC, on_ping)
    for _ in range(100):  # until the subscription is linked
        publisher.publish(PING_TOPIC, b"-1 " + stop_payload())
        time.sleep(0.02)
        if -1 in arrived:
            break
    for k in range(PINGS):
        sent[k] = time.perf_counter()
        publisher.publish(PING_TOPIC, f"{k} ".encode() + stop_payload())
        time.sleep(0.005)
    time.sleep(0.2)
    return [arrived[k] - sent[k] for k in sent if k in arrived]


def free_endpoint() -> str:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{probe.getsockname()[1]}"


def ros_rows() -> bool:
    """The two rows over ROS (see the module doc); whether both meet the target."""
    import roslibpy  # type: ignore[import-untyped]

    from cobench.hardware import shipped_profile
    from cobench.hardware.ros_arm import RosArmController
    from cobench.runtime.ros_arms.node import SimArmOptions, SimulatedRosArms

    logging.getLogger("cobench.runtime.ros_arms.bridge").setLevel(logging.ERROR)
    profile = shipped_profile("youbot-sim")
    driver = SimulatedRosArms(SimArmOptions(port=0)).start()
    client = roslibpy.Ros(host="127.0.0.1", port=driver.server.port)
    client.run(timeout=10)
    latch = EStopLatch()  # the executive's side: its controllers obey it themselves
    controllers = {
        name: RosArmController(driver.url, f"/{name}", profile, latch=latch)
        for name in layout.ARM_NAMES
    }
    sim_arms = {name: driver.bench.arm(name) for name in layout.ARM_NAMES}
    stop_topic = roslibpy.Topic(client, STOP_TOPIC, "std_msgs/msg/Bool")
    release_topic = roslibpy.Topic(client, RELEASE_TOPIC, "std_msgs/msg/String")
    stop_topic.advertise()
    release_topic.advertise()
    arrived: list[float] = []
    sent: list[float] = []
    driver.bus.subscribe(STOP_TOPIC, lambda payload: arrived.append(time.perf_counter()))

    def set_moving(trial: int) -> None:
        rest = np.asarray(layout.REST_POSE, dtype=np.float64)
        target = rest + (0.4 if trial % 2 == 0 else 0.1) * np.array([0.5, 1.0, -1.0, 1.0, 0.5])
        for controller in controllers.values():
            controller.command_joints(target, 5.0)
        _wait(lambda: all(arm.is_commanded() for arm in sim_arms.values()), 5.0, "motion")

    def engage_on_ros() -> None:
        sent.append(time.perf_counter())
        stop_topic.publish(roslibpy.Message({"data": True}))

    def release_on_ros() -> None:
        release_topic.publish(roslibpy.Message({"data": '{"by": "bench"}'}))

    try:
        _wait(lambda: client.is_connected, 5.0, "the rosbridge client")
        driven = stop_latencies(
            sim_arms,
            engage=engage_on_ros,
            release=release_on_ros,
            released=lambda: not driver.latch.engaged,
            set_moving=set_moving,
            is_stopped=lambda name, arm: not sim_arms[name].is_commanded(),
        )
        deliveries = [a - s for s, a in zip(sent, arrived, strict=False)]
        b50, b99 = np.percentile(deliveries, [50, 99])
        report(
            "rosbridge delivery of the stop (baseline)",
            f"{b50 * 1e3:.2f} ms",
            f"p50; p99 {b99 * 1e3:.2f} ms over {len(deliveries)} messages",
        )
        ok = report_row("/emergency_stop over ROS -> the ROS arms stopped", driven, deliveries)
        executive = stop_latencies(
            sim_arms,
            engage=lambda: latch.engage(time.monotonic(), "bench"),
            release=lambda: latch.release(time.monotonic(), "bench"),
            released=lambda: not latch.engaged,
            set_moving=set_moving,
            is_stopped=lambda name, arm: not sim_arms[name].is_commanded(),
        )
        ok = (
            report_row("executive's stop -> RosArmController -> stopped", executive, deliveries)
            and ok
        )
    finally:
        for controller in controllers.values():
            controller.close()
        client.close()
        driver.stop()
    return ok


def main() -> int:
    logging.getLogger("cobench.runtime.executive.emergency").setLevel(logging.ERROR)  # 400 lines
    endpoint = free_endpoint()
    owner_bus = ZenohBus(ZenohOptions(listen=(endpoint,)))
    publisher = ZenohBus(ZenohOptions(connect=(endpoint,)))
    owner = SimulatedOwner(owner_bus).start()
    try:
        baseline = delivery(owner_bus, publisher)
        for _ in range(100):  # until the owner's subscription is linked: a stop arrives
            publisher.publish(STOP_TOPIC, stop_payload())
            time.sleep(0.02)
            if owner.latch.engaged:
                break
        publisher.publish(RELEASE_TOPIC, release_payload("bench"))
        _wait(owner.released, 5.0, "the warm-up stop to be released")
        simulated = stop_latencies(
            owner.arms,
            engage=lambda: publisher.publish(STOP_TOPIC, stop_payload()),
            release=lambda: publisher.publish(RELEASE_TOPIC, release_payload("bench")),
            released=owner.released,
            set_moving=owner.set_moving,
            is_stopped=lambda name, arm: not owner.arms[name].is_commanded(),
        )
    finally:
        owner.close()
        publisher.close()
        owner_bus.close()
    if len(baseline) < PINGS // 2:
        print(f"too few deliveries measured: {len(baseline)}", file=sys.stderr)
        return 1
    b50, b99 = np.percentile(baseline, [50, 99])
    report(
        "Zenoh delivery of the stop (baseline)",
        f"{b50 * 1e3:.2f} ms",
        f"p50; p99 {b99 * 1e3:.2f} ms over {len(baseline)} messages",
    )
    ok = report_row("stop -> simulated arms stopped", simulated, baseline)
    ok = ros_rows() and ok
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
