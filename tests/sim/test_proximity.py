"""Hand-to-arm separation and arm speed on the MuJoCo workbench (the speed-and-separation
monitor's inputs), and what counts as a commanded versus a moving arm."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from cobench.scene import layout
from cobench.sim.separation import ArmProximity, ProximitySensor
from cobench.sim.workbench import Workbench

DT = 0.01

# The glove is an ellipsoid with half-axes R, 0.8 R, 0.45 R (x, y, z), R = HAND_RADIUS.
GLOVE_Y = 0.8 * layout.HAND_RADIUS
LINK_SLACK = 0.06
"""How far (m) the nearest arm geometry may lie from the TCP (fingers and wrist around it)."""


@pytest.fixture(scope="module")
def shared() -> Iterator[Workbench]:
    bench = Workbench(seed=0)
    yield bench
    bench.close()


@pytest.fixture
def bench(shared: Workbench) -> Workbench:
    shared.reset(0)
    return shared


@pytest.fixture
def sensor(bench: Workbench) -> ProximitySensor:
    return ProximitySensor(bench)


def joint_dof(bench: Workbench, joint: str) -> int:
    mujoco = bench.mujoco
    jid = mujoco.mj_name2id(bench.model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    assert jid >= 0, joint
    return int(bench.model.jnt_dofadr[jid])


def reach_pose() -> np.ndarray:
    """A pose well away from the rest pose (shoulder and elbow unfolded)."""
    q = np.array(layout.REST_POSE, dtype=np.float64)
    q[1] += 0.8
    q[2] -= 0.8
    return q


# -- separation --------------------------------------------------------------------------


def test_the_hand_at_its_start_is_far_from_both_arms(
    bench: Workbench, sensor: ProximitySensor
) -> None:
    np.testing.assert_allclose(bench.hand_position(), layout.HAND_START)
    readings = sensor.measure_all()
    assert set(readings) == set(layout.ARM_NAMES)
    for arm, reading in readings.items():
        assert isinstance(reading, ArmProximity)
        assert reading.separation > 0.3, arm
        assert reading.separation == sensor.measure(arm).separation


@pytest.mark.parametrize("arm", layout.ARM_NAMES)
def test_separation_shrinks_as_the_hand_approaches_an_arm(
    bench: Workbench, sensor: ProximitySensor, arm: str
) -> None:
    other = next(name for name in layout.ARM_NAMES if name != arm)
    tcp = bench.arm(arm).end_effector_position()
    before_other = sensor.measure(other).separation
    seen = []
    for distance in (0.3, 0.2, 0.15, 0.12):
        hand = tcp + np.array([0.0, -distance, 0.0])  # from the human's side
        bench.set_hand(hand)
        bench.step(DT)
        centre = float(np.linalg.norm(bench.hand_position() - tcp))
        assert centre == pytest.approx(distance)
        separation = sensor.measure(arm).separation
        # The glove's surface is GLOVE_Y nearer than its centre; the fingers and wrist are a
        # few cm from the TCP.
        assert 0.0 <= separation <= centre - GLOVE_Y, (distance, separation)
        assert separation >= centre - GLOVE_Y - LINK_SLACK, (distance, separation)
        seen.append(separation)
    assert seen == sorted(seen, reverse=True)
    assert len(set(seen)) == len(seen)
    # The other arm, half a metre away, stays far (it is measured separately).
    assert before_other > 0.3
    assert sensor.measure(other).separation > 0.3


def test_a_hand_over_the_gripper_interpenetrates(bench: Workbench, sensor: ProximitySensor) -> None:
    arm = "right_arm"
    bench.set_hand(bench.arm(arm).end_effector_position())
    bench.step(DT)
    assert sensor.measure(arm).separation < 0.0


# -- speed and commanded -------------------------------------------------------------------


@pytest.mark.parametrize("arm", layout.ARM_NAMES)
def test_an_arm_at_rest_is_neither_commanded_nor_moving(
    bench: Workbench, sensor: ProximitySensor, arm: str
) -> None:
    bench.step(DT)
    reading = sensor.measure(arm)
    assert reading.commanded is False
    assert reading.moving is False
    assert reading.speed == pytest.approx(0.0, abs=1e-6)
    assert bench.arm(arm).is_commanded() is False
    assert bench.arm(arm).is_moving() is False


def test_a_commanded_motion_is_commanded_and_fast_until_it_ends_and_settles(
    bench: Workbench, sensor: ProximitySensor
) -> None:
    arm = "right_arm"
    controller = bench.arm(arm)
    mujoco = bench.mujoco
    link5 = mujoco.mj_name2id(bench.model, mujoco.mjtObj.mjOBJ_BODY, f"{arm}_link_5")
    controller.command_joints(reach_pose(), 1.0)
    end = bench.time + controller.trajectory_duration
    assert sensor.measure(arm).commanded is True
    speeds, gaps = [], []
    previous = bench.data.xpos[link5].copy()
    while bench.time < end - DT:
        bench.step(DT)
        reading = sensor.measure(arm)
        assert reading.commanded is True
        assert reading.moving is True
        assert controller.is_moving() is True
        # The speed is the links' real speed: it matches the wrist's finite difference.
        here = bench.data.xpos[link5].copy()
        gaps.append(abs(reading.speed - float(np.linalg.norm(here - previous)) / DT))
        previous = here
        speeds.append(reading.speed)
    assert max(speeds) > 0.1
    assert max(gaps) < 0.1 * max(speeds) + 0.01  # links 3 and 4 may be a little faster
    # The other arm was not commanded and stays still.
    assert sensor.measure("left_arm").commanded is False
    assert sensor.measure("left_arm").speed == pytest.approx(0.0, abs=1e-6)
    for _ in range(100):  # the trajectory ends; the arm settles
        bench.step(DT)
    reading = sensor.measure(arm)
    assert reading.commanded is False
    assert reading.moving is False
    assert reading.speed < 1e-3
    assert controller.is_moving() is False
    np.testing.assert_allclose(controller.joint_positions(), reach_pose(), atol=0.02)


def test_the_fingers_travelling_count_as_commanded(
    bench: Workbench, sensor: ProximitySensor
) -> None:
    arm = "left_arm"
    controller = bench.arm(arm)
    stroke = controller.gripper() / controller.arm.finger_velocity
    controller.command_gripper(0.0)
    bench.step(DT)
    assert sensor.measure(arm).commanded is True
    assert controller.is_commanded() is True
    for _ in range(round((stroke + 0.2) / DT)):
        bench.step(DT)
    assert controller.is_commanded() is False
    assert sensor.measure(arm).commanded is False


def test_a_shoved_arm_is_moving_but_not_commanded(
    bench: Workbench, sensor: ProximitySensor
) -> None:
    """``is_moving`` says the joints are not still (whatever moved them); ``is_commanded`` and
    ``ArmProximity.moving`` only count motion the controller is playing."""
    arm = "left_arm"
    controller = bench.arm(arm)
    bench.data.qvel[joint_dof(bench, f"{arm}_joint_2")] = 1.0
    bench.step(0.002)
    reading = sensor.measure(arm)
    assert controller.is_moving() is True
    assert controller.is_commanded() is False
    assert reading.commanded is False
    assert reading.moving is False
    assert reading.speed > 0.05  # the sensor still reports how fast it goes
    for _ in range(200):  # the position actuators bring it back and it settles
        bench.step(DT)
    assert controller.is_moving() is False
    assert sensor.measure(arm).speed < 1e-3


def test_stop_ends_the_command(bench: Workbench, sensor: ProximitySensor) -> None:
    arm = "right_arm"
    controller = bench.arm(arm)
    controller.command_joints(reach_pose(), 1.0)
    for _ in range(30):
        bench.step(DT)
    assert sensor.measure(arm).commanded is True
    controller.stop()
    assert sensor.measure(arm).commanded is False
    assert controller.is_commanded() is False


def test_arm_proximity_moving_follows_commanded() -> None:
    assert ArmProximity(0.2, 0.0, commanded=True).moving is True
    assert ArmProximity(0.2, 1.0, commanded=False).moving is False
    assert ArmProximity(0.2, 1.0).commanded is False
