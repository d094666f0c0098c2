"""Command validation, the speed-limited duration and the fake controller."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cobench.robot import (
    YOUBOT_ARM,
    ArmController,
    FakeArmController,
    GripperCommand,
    JointCommand,
    StopCommand,
    max_joint_speed_duration,
    tcp_position,
    validate_gripper_command,
    validate_joint_command,
)

CANDLE = np.array(YOUBOT_ARM.candle)
V = math.pi / 2


def configurations() -> st.SearchStrategy[np.ndarray]:
    return st.tuples(*(st.floats(j.lower, j.upper) for j in YOUBOT_ARM.joints)).map(np.array)


def test_valid_commands_pass_through() -> None:
    q, duration = validate_joint_command(list(CANDLE), 2)
    assert isinstance(q, np.ndarray)
    assert q.dtype == np.float64
    assert np.array_equal(q, CANDLE)
    assert duration == 2.0
    assert validate_joint_command(YOUBOT_ARM.lower, 0.0)[1] == 0.0
    assert validate_joint_command(YOUBOT_ARM.upper, 0.0)[0] == pytest.approx(YOUBOT_ARM.upper)
    assert validate_gripper_command(0) == 0.0
    assert validate_gripper_command(0.0115) == 0.0115


@pytest.mark.parametrize(("k", "lower", "upper"), [(0, 0, 5.899), (2, -5.184, 0), (4, 0, 5.847)])
def test_out_of_limit_names_the_joint_and_its_limits(k: int, lower: float, upper: float) -> None:
    for value in (lower - 1e-6, upper + 1e-6):
        q = CANDLE.copy()
        q[k] = value
        with pytest.raises(ValueError, match=rf"joint_{k + 1} .*\[{lower:g}, {upper:g}\]"):
            validate_joint_command(q, 1.0)


@pytest.mark.parametrize(
    ("q", "duration", "match"),
    [
        (CANDLE[:4], 1.0, "shape"),
        (np.append(CANDLE, 0), 1.0, "shape"),
        ([CANDLE], 1.0, "shape"),
        ([np.nan, 1.1345, -2.5482, 1.789, 2.9], 1.0, "finite.*joint_1"),
        ("candle", 1.0, "joint angles"),
        (CANDLE, -0.1, "duration"),
        (CANDLE, math.nan, "duration"),
        (CANDLE, math.inf, "duration"),
        (CANDLE, "soon", "duration"),
    ],
)
def test_bad_joint_commands(q: object, duration: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        validate_joint_command(q, duration)  # type: ignore[arg-type]


@pytest.mark.parametrize("width", [-1e-9, 0.0116, math.nan, math.inf, "wide", None])
def test_bad_gripper_commands(width: object) -> None:
    with pytest.raises(ValueError, match="gripper width"):
        validate_gripper_command(width)  # type: ignore[arg-type]


@given(configurations(), configurations())
def test_speed_limited_duration(a: np.ndarray, b: np.ndarray) -> None:
    t = max_joint_speed_duration(a, b)
    assert t == pytest.approx(np.max(np.abs(b - a)) / V)
    assert t == max_joint_speed_duration(b, a)
    assert max_joint_speed_duration(a, a) == 0.0
    if t > 1e-9:
        # At that duration the fastest joint moves exactly at its limit.
        assert np.max(np.abs(b - a) / t) == pytest.approx(V)


def test_speed_limited_duration_checks_input() -> None:
    with pytest.raises(ValueError, match="q_to"):
        max_joint_speed_duration(CANDLE, CANDLE[:3])


def test_fake_is_an_arm_controller() -> None:
    assert isinstance(FakeArmController(), ArmController)


def test_fake_starts_at_the_candle_and_checks_q0() -> None:
    fake = FakeArmController()
    assert np.array_equal(fake.joint_positions(), CANDLE)
    assert fake.gripper() == 0.0
    assert not fake.is_moving()
    with pytest.raises(ValueError, match="joint_3"):
        FakeArmController(q0=[1, 1, 1, 1, 1])
    with pytest.raises(ValueError, match="base"):
        FakeArmController(base=np.eye(3))


@given(configurations(), st.floats(0.0, 1.0))
def test_fake_interpolates_linearly(target: np.ndarray, fraction: float) -> None:
    fake = FakeArmController()
    duration = max_joint_speed_duration(CANDLE, target) + 1.0
    fake.command_joints(target, duration)
    fake.advance(fraction * duration)
    expected = CANDLE + min(1.0, fraction) * (target - CANDLE)
    assert np.allclose(fake.joint_positions(), expected, atol=1e-12)
    assert fake.is_moving() == (fraction < 1.0)


def test_fake_arrives_and_stays() -> None:
    fake = FakeArmController()
    target = CANDLE + 0.2
    fake.command_joints(target, 1.0)
    for _ in range(10):
        fake.advance(0.1)
    assert np.allclose(fake.joint_positions(), target)
    fake.advance(5.0)
    assert np.array_equal(fake.joint_positions(), target)
    assert not fake.is_moving()


def test_fake_never_exceeds_speed_limits() -> None:
    fake = FakeArmController()
    target = CANDLE.copy()
    target[0] += 1.5  # needs 1.5 / (pi/2) = 0.955 s
    fake.command_joints(target, 0.1)
    command = fake.commands[-1]
    assert isinstance(command, JointCommand)
    assert command.duration == 0.1
    assert command.effective == pytest.approx(1.5 / V)
    fake.advance(0.5)
    assert fake.joint_positions()[0] == pytest.approx(CANDLE[0] + 0.5 * V)
    fake.advance(0.5)
    assert np.allclose(fake.joint_positions(), target)


def test_fake_recommand_starts_from_where_it_is() -> None:
    fake = FakeArmController()
    fake.command_joints(CANDLE + 0.4, 2.0)
    fake.advance(1.0)
    halfway = fake.joint_positions()
    fake.command_joints(CANDLE, 1.0)
    fake.advance(0.5)
    assert np.allclose(fake.joint_positions(), (halfway + CANDLE) / 2)


def test_fake_stop_halts_arm_and_gripper() -> None:
    fake = FakeArmController()
    fake.command_joints(CANDLE + 0.4, 2.0)
    fake.command_gripper(0.0115)
    fake.advance(0.25)
    fake.stop()
    q, width = fake.joint_positions(), fake.gripper()
    assert not fake.is_moving()
    fake.advance(3.0)
    assert np.array_equal(fake.joint_positions(), q)
    assert fake.gripper() == width
    assert 0 < width < 0.0115


def test_fake_gripper_moves_at_finger_speed() -> None:
    fake = FakeArmController()
    fake.command_gripper(0.01)
    fake.advance(0.25)
    assert fake.gripper() == pytest.approx(0.25 * YOUBOT_ARM.finger_velocity)
    assert fake.is_moving()
    fake.advance(1.0)
    assert fake.gripper() == 0.01
    assert not fake.is_moving()


def test_fake_rejects_bad_commands_and_sends_nothing() -> None:
    fake = FakeArmController()
    bad_q = CANDLE.copy()
    bad_q[1] = 3.0
    with pytest.raises(ValueError, match="joint_2"):
        fake.command_joints(bad_q, 1.0)
    with pytest.raises(ValueError, match="duration"):
        fake.command_joints(CANDLE + 0.1, -1.0)
    with pytest.raises(ValueError, match="gripper"):
        fake.command_gripper(0.02)
    with pytest.raises(ValueError, match="dt"):
        fake.advance(-1.0)
    fake.advance(1.0)
    assert fake.commands == []
    assert np.array_equal(fake.joint_positions(), CANDLE)
    assert not fake.is_moving()


def test_fake_logs_commands_with_their_time() -> None:
    fake = FakeArmController()
    fake.command_joints(CANDLE + 0.1, 1.0)
    fake.advance(0.5)
    fake.command_gripper(0.005)
    fake.advance(0.5)
    fake.stop()
    kinds = [type(c) for c in fake.commands]
    assert kinds == [JointCommand, GripperCommand, StopCommand]
    assert [c.time for c in fake.commands] == [0.0, 0.5, 1.0]


def test_fake_end_effector_uses_its_base() -> None:
    base = np.eye(4)
    base[:3, 3] = (0.25, 0.3, 0.0)
    fake = FakeArmController(base=base)
    assert np.allclose(fake.end_effector_position(), tcp_position(CANDLE) + base[:3, 3])
    fake.command_joints(CANDLE + 0.3, 0.0)
    fake.advance(0.1)
    assert np.allclose(
        fake.end_effector_position(), tcp_position(fake.joint_positions(), base=base)
    )


def test_zero_length_zero_duration_move_is_immediate() -> None:
    fake = FakeArmController()
    fake.command_joints(CANDLE, 0.0)
    assert not fake.is_moving()
    assert np.array_equal(fake.joint_positions(), CANDLE)
