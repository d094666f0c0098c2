"""``RosArmController`` against simulated arms served through exactly a ros2_control arm's
ROS interfaces (joint states, a JointTrajectoryController's topic, a forward gripper
controller) by the project's rosbridge gateway on loopback, with roslibpy as the client."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import roslibpy

from cobench.hardware import shipped_profile
from cobench.hardware.ros_arm import (
    ArmConnectionError,
    ArmStoppedError,
    RosArmController,
    trajectory_message,
)
from cobench.robot.estop import EStopLatch
from cobench.runtime.bus import InProcessBus
from cobench.runtime.ros_arms.bridge import RosArmBridge
from cobench.runtime.ros_arms.node import SimArmOptions, SimulatedRosArms
from cobench.runtime.rosbridge.gateway import RosbridgeGateway
from cobench.runtime.rosbridge.server import RosbridgeServer
from cobench.scene import layout
from cobench.sim import Workbench

ARM = "left_arm"
DELTA = np.array([0.2, 0.2, -0.2, 0.2, 0.2])
"""A step that stays within the limits from the rest pose (joint 3 is at its top there)."""
PROFILE = shipped_profile("youbot-sim")


def wait_until(condition, what: str, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


@pytest.fixture(scope="module")
def arms() -> Iterator[SimulatedRosArms]:
    with SimulatedRosArms(SimArmOptions(port=0)) as served:
        yield served


@pytest.fixture(autouse=True)
def released(arms: SimulatedRosArms) -> Iterator[None]:
    """Each test starts with the driver's stop released, whatever the one before left."""
    yield
    if arms.latch.engaged:
        arms.emergency.release("the test")


def departed(arms: SimulatedRosArms, close: Callable[[], object]) -> None:
    """``close()`` a client that commanded the arm, and wait until the driver has held the
    arm for its departure, so that the hold cannot land on a later test's motion."""
    departures = arms.bridge.departures
    close()
    wait_until(lambda: arms.bridge.departures > departures, "the driver to see it go")


@pytest.fixture
def controller(arms: SimulatedRosArms) -> Iterator[RosArmController]:
    arm = RosArmController(arms.url, f"/{ARM}", PROFILE, base=layout.arm_base_pose(ARM))
    try:
        yield arm
    finally:
        departed(arms, arm.close)


def test_a_command_beyond_the_profiles_limits_is_refused_and_nothing_is_sent(
    arms: SimulatedRosArms,
) -> None:
    soft = shipped_profile("youbot")  # the real driver's soft limits, narrower than the model's
    arm = RosArmController(arms.url, f"/{ARM}", soft)
    try:
        before, sent = arm.joint_positions(), arm.sent
        target = before.copy()
        target[3] = 3.5  # within the model's joint_4 limit, beyond the driver's 3.4292
        with pytest.raises(ValueError, match=r"arm_joint_4 = 3\.5 rad is outside"):
            arm.command_joints(target, 1.0)
        with pytest.raises(ValueError, match="gripper width"):
            arm.command_gripper(0.05)
        assert arm.sent == sent
        time.sleep(0.2)
        assert np.allclose(arm.joint_positions(), before, atol=1e-3)
    finally:
        departed(arms, arm.close)


@pytest.fixture
def publish(arms: SimulatedRosArms) -> Iterator[Callable[[dict], None]]:
    """Sends a raw JointTrajectory to the arm as any rosbridge client may, and waits until
    the arm side has it and has had a step to play it. The client stays connected until the
    test ends (a commander that goes leaves its arm holding)."""
    client = roslibpy.Ros(host="127.0.0.1", port=arms.server.port)
    client.run(timeout=10)
    topic = roslibpy.Topic(client, f"/{ARM}/arm_controller/joint_trajectory",
                           "trajectory_msgs/msg/JointTrajectory")  # fmt: skip
    topic.advertise()

    def send(message: dict) -> None:
        received = arms.bridge.received
        topic.publish(roslibpy.Message(message))
        wait_until(lambda: arms.bridge.received > received, "the bridge to get the command")
        time.sleep(0.05)

    try:
        yield send
    finally:
        departed(arms, client.close)


def test_the_arm_side_refuses_a_trajectory_naming_a_joint_it_does_not_have(
    arms: SimulatedRosArms, controller: RosArmController, publish: Callable[[dict], None]
) -> None:
    before = controller.joint_positions()
    names = list(PROFILE.joints)
    names[4] = "wrist_roll"
    refused = len(arms.bridge.refused)
    publish(trajectory_message(tuple(names), before + DELTA, 1.0))
    wait_until(lambda: len(arms.bridge.refused) > refused, "the refusal")
    assert "the arm has no joint wrist_roll" in arms.bridge.refused[refused]
    assert np.allclose(controller.joint_positions(), before, atol=1e-3)


def test_the_arm_side_refuses_a_trajectory_beyond_its_limits_whole(
    arms: SimulatedRosArms, controller: RosArmController, publish: Callable[[dict], None]
) -> None:
    before = controller.joint_positions()
    message = trajectory_message(PROFILE.joints, before + DELTA, 1.0)
    beyond = (before + DELTA).tolist()
    beyond[1] = 9.0
    message["points"].append({**message["points"][0], "positions": beyond,
                              "time_from_start": {"sec": 2, "nanosec": 0}})  # fmt: skip
    refused = len(arms.bridge.refused)
    publish(message)
    wait_until(lambda: len(arms.bridge.refused) > refused, "the refusal")
    assert "arm_joint_2 = 9 rad is outside" in arms.bridge.refused[refused]
    time.sleep(0.3)
    assert np.allclose(controller.joint_positions(), before, atol=1e-3)  # not even point 1


def test_a_trajectory_of_several_points_is_played_to_its_last(
    arms: SimulatedRosArms, controller: RosArmController, publish: Callable[[dict], None]
) -> None:
    start = controller.joint_positions()
    first, last = start + DELTA / 2, start + DELTA * 1.5
    message = trajectory_message(PROFILE.joints, first, 0.6)
    message["points"].append({**message["points"][0], "positions": last.tolist(),
                              "time_from_start": {"sec": 1, "nanosec": 200_000_000}})  # fmt: skip
    publish(message)
    seen = []

    def at_last() -> bool:
        seen.append(controller.joint_positions())
        return bool(np.allclose(seen[-1], last, atol=0.01))

    wait_until(at_last, "the last point")
    # the first segment is played to its end (where the arm comes to rest) before the next
    assert min(float(np.max(np.abs(q - first))) for q in seen) < 0.01
    controller.command_joints(start, 0.0)
    wait_until(lambda: not controller.is_moving(), "the way back")


def test_an_arm_whose_commander_goes_holds_where_it_is(arms: SimulatedRosArms) -> None:
    arm = RosArmController(arms.url, f"/{ARM}", PROFILE)
    start = arm.joint_positions()
    far = start.copy()
    far[0] += 1.5  # about two seconds' travel, as fast as the speed limit allows
    arm.command_joints(far, 0.0)
    time.sleep(0.8)
    departed(arms, arm.close)  # gone mid-motion
    watcher = RosArmController(arms.url, f"/{ARM}", PROFILE)
    try:
        wait_until(lambda: not watcher.is_moving(), "the arm to hold", timeout=5)
        held = watcher.joint_positions()
        assert 0.1 < held[0] - start[0] < 1.3  # stopped on the way, not at the target
        time.sleep(0.3)
        assert np.allclose(watcher.joint_positions(), held, atol=1e-3)
        watcher.command_joints(start, 0.0)
        wait_until(lambda: not watcher.is_moving(), "the way back")
    finally:
        departed(arms, watcher.close)


# -- failures, on an arm side the test steps itself ------------------------------------------


@pytest.fixture
def stepped() -> Iterator[tuple[RosArmBridge, RosbridgeServer, Workbench]]:
    bench = Workbench()
    bus = InProcessBus()
    bridge = RosArmBridge(bus, {f"/{ARM}": bench.arm(ARM)}, PROFILE)
    states, commands = bridge.topic_specs()
    gateway = RosbridgeGateway(bus, topics=states, client_topics=commands, services=(),
                               on_disconnect=bridge.client_gone)  # fmt: skip
    server = RosbridgeServer(gateway, port=0).start()
    bridge.publish_states(bench.time)
    try:
        yield bridge, server, bench
    finally:
        server.stop()
        gateway.close()
        bridge.close()
        bus.close()
        bench.close()


def test_a_quiet_state_stream_stops_the_arm_and_raises(
    stepped: tuple[RosArmBridge, RosbridgeServer, Workbench],
) -> None:
    bridge, server, bench = stepped
    quick = dataclasses.replace(PROFILE, state_timeout=0.3)
    with RosArmController(server.url.rstrip("/"), f"/{ARM}", quick) as arm:
        arm.command_joints(arm.joint_positions() + np.array([0.5, 0.3, 0, 0, 0]), 2.0)
        wait_until(lambda: bridge.received == 1, "the command")
        bridge.apply(bench.time)
        bench.step(0.2)  # moving; and then no more states come
        time.sleep(0.4)
        with pytest.raises(ArmConnectionError, match=r"no joint state for .* the arm was told"):
            arm.is_moving()
        wait_until(lambda: bridge.received == 2, "the stop")
        bridge.apply(bench.time)
        held = bench.arm(ARM).joint_positions()
        bench.step(0.3)
        assert np.allclose(bench.arm(ARM).joint_positions(), held, atol=2e-3)
        with pytest.raises(ArmConnectionError):  # and from then on
            arm.joint_positions()


def test_a_lost_connection_raises_on_every_call(
    stepped: tuple[RosArmBridge, RosbridgeServer, Workbench],
) -> None:
    _, server, _ = stepped
    arm = RosArmController(server.url.rstrip("/"), f"/{ARM}", PROFILE)
    try:
        arm.joint_positions()
        server.stop()
        wait_until(lambda: arm.failure is not None, "the close to be seen")
        with pytest.raises(ArmConnectionError, match=r"connection .* was lost"):
            arm.command_joints(arm.profile.arm.candle, 1.0)
    finally:
        arm.close()


def test_a_server_that_is_not_there_is_a_clear_error() -> None:
    quick = dataclasses.replace(PROFILE, connect_timeout=0.5)
    with pytest.raises(ArmConnectionError, match="could not reach the rosbridge server"):
        RosArmController("ws://127.0.0.1:9", "/arm", quick)
    with pytest.raises(ValueError, match="ws://HOST:PORT"):
        RosArmController("http://127.0.0.1:9090", "/arm", quick)


def test_the_arm_sides_emergency_stop_holds_both_arms_until_a_person_releases_it(
    arms: SimulatedRosArms, controller: RosArmController
) -> None:
    client = roslibpy.Ros(host="127.0.0.1", port=arms.server.port)
    client.run(timeout=10)
    stop = roslibpy.Topic(client, "/emergency_stop", "std_msgs/msg/Bool")
    release = roslibpy.Topic(client, "/emergency_stop/release", "std_msgs/msg/String")
    stop.advertise()
    release.advertise()
    try:
        start = controller.joint_positions()
        far = start + np.array([1.2, 0.0, 0.0, 0.0, 0.0])
        controller.command_joints(far, 0.0)
        time.sleep(0.6)
        stop.publish(roslibpy.Message({"data": True}))
        wait_until(lambda: arms.latch.engaged, "the stop to engage")
        wait_until(lambda: not controller.is_moving(), "the arm to hold", timeout=5)
        held = controller.joint_positions()
        assert held[0] < far[0] - 0.1  # stopped on the way
        refused = len(arms.bridge.refused)
        controller.command_joints(far, 0.0)  # refused while the stop holds
        stop.publish(roslibpy.Message({"data": False}))  # "not stopped" releases nothing
        wait_until(lambda: len(arms.bridge.refused) > refused, "the refusal")
        assert "emergency stop is engaged" in arms.bridge.refused[-1]
        time.sleep(0.3)
        assert arms.latch.engaged
        assert np.allclose(controller.joint_positions(), held, atol=2e-3)
        release.publish(roslibpy.Message({"data": '{"by": "ada"}'}))
        wait_until(lambda: not arms.latch.engaged, "the release")
        controller.command_joints(start, 0.0)
        wait_until(lambda: np.allclose(controller.joint_positions(), start, atol=0.01), "back")
    finally:
        client.close()


def test_a_controller_given_the_latch_stops_at_once_and_refuses_commands_while_it_holds(
    arms: SimulatedRosArms,
) -> None:
    latch = EStopLatch()
    arm = RosArmController(arms.url, f"/{ARM}", PROFILE, latch=latch)
    try:
        start = arm.joint_positions()
        far = start + np.array([1.2, 0.0, 0.0, 0.0, 0.0])
        arm.command_joints(far, 0.0)
        time.sleep(0.6)
        latch.engage(time.monotonic(), "test")  # the listener sends the stop
        wait_until(lambda: not arm.is_moving(), "the arm to hold", timeout=5)
        held = arm.joint_positions()
        assert held[0] < far[0] - 0.1
        sent = arm.sent
        with pytest.raises(ArmStoppedError, match="emergency stop is engaged"):
            arm.command_joints(far, 0.0)
        with pytest.raises(ArmStoppedError):
            arm.command_gripper(0.005)
        assert arm.sent == sent
        latch.release(time.monotonic(), "ada")
        arm.command_joints(start, 0.0)
        wait_until(lambda: np.allclose(arm.joint_positions(), start, atol=0.01), "back")
    finally:
        departed(arms, arm.close)


def test_joint_states_whose_stamps_go_back_are_not_fresh(
    stepped: tuple[RosArmBridge, RosbridgeServer, Workbench],
) -> None:
    bridge, server, bench = stepped
    bench.step(0.5)
    bridge.publish_states(bench.time)
    with RosArmController(server.url.rstrip("/"), f"/{ARM}", PROFILE) as arm:
        newest = arm.wait_for_state(0.4, 5.0)
        assert newest is not None
        bridge.publish_states(0.1)  # a driver restarted: its clock went back
        wait_until(lambda: arm.bad_states == 1, "the old state to be dropped")
        assert "older than the newest" in arm.last_bad_state
        assert arm.wait_for_state(-1.0, 0.1) == newest
