"""An episode whose robot drives its arms over ROS: the executive's arms are
``RosArmController``s, talking rosbridge to a loopback server in front of the episode's own
simulated arms (``cobench run --arms ros``).

The arm side is the simulated ros2_control arm of ``cobench node sim-arm --ros``
(:class:`~cobench.runtime.ros_arms.bridge.RosArmBridge`), on the episode's workbench instead of
one of its own, so the arms the ROS messages move are the ones that push the blocks. The
episode keeps its simulated time: before each robot tick the arm side publishes the joint
states of that instant and the tick waits until every controller has them; after it, the tick
waits until the arm side has every command the controllers sent, and plays them before the
next physics step. Every reading and command thus crosses a real WebSocket, as JSON, through
roslibpy, in lockstep with the simulation.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from cobench.hardware.profile import RosArmProfile, shipped_profile
from cobench.hardware.ros_arm import ArmConnectionError, RosArmController
from cobench.runtime.bus import InProcessBus
from cobench.runtime.executive import CooperativeExecutive, Event, ExecutiveView, Senses, Work
from cobench.runtime.ros_arms.bridge import RosArmBridge
from cobench.runtime.rosbridge.gateway import RosbridgeGateway
from cobench.runtime.rosbridge.server import RosbridgeServer
from cobench.scenarios.robot import robot_executive
from cobench.scene import layout

if TYPE_CHECKING:
    from cobench.scenarios.episode import Episode, RobotFactory

SYNC_TIMEOUT = 30.0
"""Seconds a tick waits for the joint states or the commands to cross (a loaded machine)."""


class RosArmsRobot:
    """The robot's executive with its arms over ROS; an ``ExecutiveView`` for the episode."""

    def __init__(self, episode: Episode, profile: RosArmProfile) -> None:
        self._episode = episode
        self._bus = InProcessBus()
        arms = {f"/{name}": episode.bench.arm(name) for name in layout.ARM_NAMES}
        self.bridge = RosArmBridge(self._bus, arms, profile)
        states, commands = self.bridge.topic_specs()
        self._gateway = RosbridgeGateway(
            self._bus,
            topics=states,
            client_topics=commands,
            services=(),
            on_disconnect=self.bridge.client_gone,
        )
        self._server = RosbridgeServer(self._gateway, port=0)
        self.controllers: dict[str, RosArmController] = {}
        try:
            self._server.start()
            self.bridge.publish_states(episode.bench.time)
            # in lockstep the states come when the simulation is there: a slow step on a
            # loaded machine is not a quiet stream
            patient = _patient(profile)
            for name in layout.ARM_NAMES:
                self.controllers[name] = RosArmController(
                    self._server.url.rstrip("/"),
                    f"/{name}",
                    patient,
                    base=layout.arm_base_pose(name),
                )
            self._executive: CooperativeExecutive = robot_executive(
                episode.config,
                episode.robot_tree,
                episode.plans,
                self.controllers,
                episode.world,
                episode.bench.state,
            )
        except BaseException:
            self.close()  # nothing half-built outlives a failed start
            raise

    # -- ExecutiveView ------------------------------------------------------------------

    @property
    def events(self) -> list[Event]:
        return self._executive.events

    @property
    def executing(self) -> str | None:
        return self._executive.executing

    @property
    def done_order(self) -> list[str]:
        return self._executive.done_order

    def job(self, arm: str) -> tuple[Work, str | None] | None:
        return self._executive.job(arm)

    def tick(self, senses: Senses) -> list[Event]:
        """Publish the arms' states of now, wait until every controller has them, tick, then
        wait for every command sent and play them before the next physics step."""
        now = self._episode.bench.time
        self.bridge.publish_states(now)
        for name, controller in self.controllers.items():
            if controller.wait_for_state(now - 1e-6, SYNC_TIMEOUT) is None:
                raise ArmConnectionError(
                    f"arm {name}: its joint state of t = {now:.3f} s did not come within "
                    f"{SYNC_TIMEOUT:g} s"
                    + (f" ({controller.failure})" if controller.failure else "")
                )
        events = self._executive.tick(senses)
        sent = sum(controller.sent for controller in self.controllers.values())
        deadline = time.monotonic() + SYNC_TIMEOUT
        while self.bridge.received < sent:
            if time.monotonic() > deadline:
                raise ArmConnectionError(
                    f"{sent - self.bridge.received} arm commands did not arrive within "
                    f"{SYNC_TIMEOUT:g} s"
                )
            time.sleep(0.0002)
        self.bridge.apply(now)
        return events

    def close(self) -> None:
        """Disconnect the controllers and stop the arm side's server."""
        for controller in self.controllers.values():
            controller.close()
        self._server.stop()
        self._gateway.close()
        self.bridge.close()
        self._bus.close()


def _patient(profile: RosArmProfile) -> RosArmProfile:
    """``profile`` with a state timeout as long as a tick may wait: in lockstep the states
    come when the simulation is there, however long a step took on a loaded machine."""
    import dataclasses

    return dataclasses.replace(profile, state_timeout=SYNC_TIMEOUT * 2)


def ros_arms_robot(profile: RosArmProfile | None = None) -> RobotFactory:
    """An episode's ``robot`` factory: its executive drives the arms over ROS (the simulated
    youBot's profile by default: the limits the shipped skills are solved within)."""
    chosen = shipped_profile("youbot-sim") if profile is None else profile

    def build(episode: Episode) -> ExecutiveView:
        return RosArmsRobot(episode, chosen)

    return build
