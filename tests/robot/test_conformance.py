"""The conformance check passes the fake and catches broken controllers."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

from cobench.robot import (
    YOUBOT_ARM,
    ConformanceError,
    ConformanceLimits,
    FakeArmController,
    check_controller,
)
from cobench.robot.controller import max_joint_speed_duration
from cobench.robot.kinematics import FloatArray


def test_fake_passes() -> None:
    fake = FakeArmController()
    passed = check_controller(fake, fake.advance)
    assert "rejects invalid commands without moving" in passed
    assert len(passed) == 9
    assert "a moving gripper is_moving(), and stop() halts it" in passed
    assert not fake.is_moving()


def test_fake_on_a_placed_base_passes_the_absolute_check() -> None:
    base = np.eye(4)
    base[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    base[:3, 3] = (0.25, 0.3, 0.05)
    fake = FakeArmController(base=base, q0=np.array(YOUBOT_ARM.lower) + 0.2)
    check_controller(fake, fake.advance, base=base)
    # Absolute check against the wrong base fails; the frame-free one still passes.
    fake = FakeArmController(base=base)
    with pytest.raises(ConformanceError, match="forward kinematics"):
        check_controller(fake, fake.advance, base=np.eye(4))


def test_custom_home_and_limits() -> None:
    fake = FakeArmController()
    home = np.array([1.0, 1.0, -2.0, 1.5, 1.0])
    check_controller(fake, fake.advance, home=home, limits=ConformanceLimits(dt=0.05))


class IgnoresLimits(FakeArmController):
    """Skips validation: moves wherever it is told."""

    def command_joints(self, q: npt.ArrayLike, duration: float) -> None:
        target = np.asarray(q, dtype=float)
        if target.shape != (5,) or not np.all(np.isfinite(target)):
            raise ValueError("bad shape")
        self._from, self._to = self._q.copy(), target
        self._start, self._duration = self.time, max(float(duration), 0.1)


class RaisesTypeError(FakeArmController):
    def command_gripper(self, width: float) -> None:
        if not 0.0 <= width <= self.arm.finger_max:
            raise TypeError("bad width")
        super().command_gripper(width)


class MovesThenRejects(FakeArmController):
    """Starts the gripper before validating."""

    def command_gripper(self, width: float) -> None:
        self._gripper_target = 0.005
        super().command_gripper(width)


class NeverMoving(FakeArmController):
    def is_moving(self) -> bool:
        return False


class AlwaysMoving(FakeArmController):
    def is_moving(self) -> bool:
        return True


class IgnoresStop(FakeArmController):
    def stop(self) -> None:
        pass


class TooFast(FakeArmController):
    """Does not stretch durations to the speed limits."""

    def command_joints(self, q: npt.ArrayLike, duration: float) -> None:
        super().command_joints(q, duration)
        self._duration = float(duration)
        if self._duration == 0.0:
            self._q = self._to.copy()


class Sags(FakeArmController):
    """Settles 0.05 rad short on joint 2 (a weak drive)."""

    def joint_positions(self) -> FloatArray:
        q = super().joint_positions()
        q[1] = max(q[1] - 0.05, 0.0)
        return q


class WrongTcp(FakeArmController):
    def end_effector_position(self) -> FloatArray:
        return super().end_effector_position() + (self.joint_positions()[0] - 2.9) * 0.1


class StuckGripper(FakeArmController):
    def command_gripper(self, width: float) -> None:
        super().command_gripper(width)
        self._gripper_target = self._gripper


class GripperNotMoving(FakeArmController):
    """Reports rest while only the fingers travel (the joints are still)."""

    def is_moving(self) -> bool:
        return self.time < self._start + self._duration


class FingersIgnoreStop(FakeArmController):
    """stop() halts the joints but lets the fingers go on closing."""

    def stop(self) -> None:
        target = self._gripper_target
        super().stop()
        self._gripper_target = target


class BadShape(FakeArmController):
    def joint_positions(self) -> FloatArray:
        return super().joint_positions()[:4]


class LateStart(FakeArmController):
    """Arrives on time but reports rest before the motion ends."""

    def is_moving(self) -> bool:
        return super().is_moving() and self.time - self._start < 0.1


@pytest.mark.parametrize(
    ("cls", "match"),
    [
        (IgnoresLimits, "was accepted; expected ValueError"),
        (RaisesTypeError, "raised TypeError"),
        (MovesThenRejects, "was rejected but the controller is_moving"),
        (NeverMoving, "is_moving\\(\\) was False"),
        (AlwaysMoving, "still is_moving"),
        (IgnoresStop, "after stop"),
        (TooFast, "rad/s, above its limit"),
        (Sags, "joint_2 settled"),
        (WrongTcp, "forward kinematics"),
        (StuckGripper, "gripper\\(\\) ="),
        (GripperNotMoving, "while the fingers travel"),
        (FingersIgnoreStop, "fingers moved .* after stop"),
        (BadShape, "joint_positions\\(\\) must be"),
        (LateStart, "is_moving\\(\\) was False"),
    ],
)
def test_broken_controllers_fail(cls: type[FakeArmController], match: str) -> None:
    controller = cls()
    with pytest.raises(ConformanceError, match=match):
        check_controller(controller, controller.advance)


def test_conformance_error_is_an_assertion_error() -> None:
    assert issubclass(ConformanceError, AssertionError)


def test_speed_limit_holds_on_the_fake_during_checks() -> None:
    fake = FakeArmController()
    check_controller(fake, fake.advance)
    for command in fake.commands:
        if hasattr(command, "effective"):
            assert command.effective >= command.duration
    assert max_joint_speed_duration(fake.joint_positions(), fake.joint_positions()) == 0.0
