"""``cobench node sim-arm --ros``: the simulated workbench's arms as ros2_control arms behind a
rosbridge server, stepped in real time, for ``RosArmController`` to drive exactly as it drives
a lab's arms (the conformance check, a whole episode).

It is a driver, not a cobench node: it serves only the ROS interfaces (``/left_arm/...`` and
``/right_arm/...``: :mod:`cobench.runtime.ros_arms.bridge`) on its own rosbridge WebSocket,
joins no Zenoh bus, and knows nothing of tasks or skills. Like a lab's driver it has an
emergency stop both arms obey, on the same topics as every arm owner's
(:mod:`cobench.runtime.executive.emergency`): ``/emergency_stop`` (``std_msgs/Bool``, true
engages), ``/emergency_stop/release`` (a person's name), ``/emergency_stop/state`` (latched),
and ``/executive/heartbeat``, whose loss, once one came, engages it too; ``SIGUSR1``
engages it as well.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from pathlib import Path

from cobench.hardware.profile import RosArmProfile, profile_argument
from cobench.robot.estop import EStopLatch
from cobench.runtime.bus import InProcessBus
from cobench.runtime.executive.emergency import (
    HEARTBEAT_TOPIC,
    RELEASE_TOPIC,
    STATE_TOPIC,
    STOP_TOPIC,
    EmergencyStopNode,
)
from cobench.runtime.pacing import Pacer
from cobench.runtime.ros_arms.bridge import RosArmBridge
from cobench.runtime.rosbridge.gateway import RosbridgeGateway
from cobench.runtime.rosbridge.messages import BOOL, STRING, TopicSpec
from cobench.runtime.rosbridge.server import RosbridgeServer
from cobench.scene import layout

log = logging.getLogger(__name__)

TICK = 0.01
"""Simulated seconds between the commands played and the joint states published (100 Hz)."""


@dataclass(frozen=True, slots=True)
class SimArmOptions:
    """Where the simulated arms serve and how.

    Attributes:
        host: the WebSocket address (loopback; beyond it needs ``token``).
        port: the WebSocket port (0: a free one).
        token: the shared secret clients present (``?token=`` or ``Authorization: Bearer``).
        profile: a shipped profile's name or a profile file (the simulated youBot's:
            the driver's names, the limits the model has).
        speed: times real time.
        seed: the workbench's seed.
    """

    host: str = "127.0.0.1"
    port: int = 9090
    token: str | None = None
    profile: str | Path = "youbot-sim"
    speed: float = 1.0
    seed: int = 0


class SimulatedRosArms:
    """The workbench's arms, served as ros2_control arms, in a background thread."""

    def __init__(self, options: SimArmOptions) -> None:
        from cobench.sim import Workbench

        if not options.speed > 0:
            raise ValueError(f"speed must be > 0 times real time, got {options.speed}")
        self.options = options
        self.profile: RosArmProfile = profile_argument(options.profile)
        self.bench = Workbench(seed=options.seed)
        self.bus = InProcessBus()
        arms = {f"/{name}": self.bench.arm(name) for name in layout.ARM_NAMES}
        self.latch = EStopLatch()
        self.bridge = RosArmBridge(self.bus, arms, self.profile, latch=self.latch)
        self.emergency = EmergencyStopNode(self.bus, self.latch, owner="sim-arm")
        states, commands = self.bridge.topic_specs()
        self.gateway = RosbridgeGateway(
            self.bus,
            topics=(*states, TopicSpec(STATE_TOPIC, STRING, reliable=True, latched=True)),
            client_topics=(
                *commands,
                TopicSpec(STOP_TOPIC, BOOL, reliable=True),
                TopicSpec(RELEASE_TOPIC, STRING, reliable=True),
                TopicSpec(HEARTBEAT_TOPIC, STRING),
            ),
            services=(),
            on_disconnect=self.bridge.client_gone,
        )
        self.server = RosbridgeServer(
            self.gateway, host=options.host, port=options.port, token=options.token
        )
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim-arms", daemon=True)
        self.error: BaseException | None = None

    @property
    def url(self) -> str:
        """Where clients connect (``ws://HOST:PORT``), once started."""
        return self.server.url.rstrip("/")

    def start(self) -> SimulatedRosArms:
        """Serve and step."""
        self.emergency.start()
        self.server.start()
        self.bridge.publish_states(self.bench.time)
        self._thread.start()
        return self

    def _run(self) -> None:
        pacer = Pacer(self.options.speed, self._stop)
        bench, bridge = self.bench, self.bridge
        try:
            while not self._stop.is_set():
                bridge.apply(bench.time)
                bench.step(TICK)
                bridge.publish_states(bench.time)
                pacer.wait_for(bench.time)
        except BaseException as error:  # the driver died: say so, and stop serving
            self.error = error
            log.exception("the simulated arms stopped")

    def stop(self) -> None:
        """Stop stepping and serving."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)
        self.server.stop()
        self.gateway.close()
        self.emergency.close()
        self.bridge.close()
        self.bus.close()
        self.bench.close()

    def __enter__(self) -> SimulatedRosArms:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def run_sim_arms(options: SimArmOptions) -> int:
    """``cobench node sim-arm --ros`` until SIGINT or SIGTERM: the exit code (2: it could not
    start, with one line saying why)."""
    import sys

    from cobench.hardware.profile import ProfileError
    from cobench.runtime.endpoints import EndpointError
    from cobench.runtime.executive.emergency import install_stop_signal
    from cobench.runtime.signals import stop_on_signals

    try:
        arms = SimulatedRosArms(options)
    except (ProfileError, EndpointError, ValueError) as error:
        print(f"cobench node sim-arm: {error}", file=sys.stderr)
        return 2
    try:
        arms.start()
    except OSError as error:
        print(f"cobench node sim-arm: cannot serve on {options.host}:{options.port}: {error}",
              file=sys.stderr)  # fmt: skip
        arms.stop()
        return 2
    names = ", ".join(f"/{name}" for name in layout.ARM_NAMES)
    print(
        f"sim-arm node ready: ros2_control arms {names} ({arms.profile.name}) at {arms.url}",
        flush=True,
    )
    restore = install_stop_signal(lambda: arms.emergency.engage("signal"))
    try:
        with stop_on_signals() as stop:
            while not stop.wait(0.5):
                if arms.error is not None:
                    print(f"cobench node sim-arm: the simulation failed: {arms.error}",
                          file=sys.stderr)  # fmt: skip
                    return 1
    finally:
        restore()
        arms.stop()
    return 0
