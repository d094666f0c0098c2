"""A playing trajectory's joint actuator values are planned for many physics steps at once;
every value written must be, bit for bit, what the trajectory's setpoint at that instant
gives: ``(position + lead * velocity).clip(low, high)`` from ``CommandState.reference``."""

from __future__ import annotations

import numpy as np
import pytest

from cobench.robot.command_state import CommandState
from cobench.scene import layout
from cobench.sim.arm import PLANNED_STEPS, SimArmController
from cobench.sim.workbench import Workbench

ARM = "left_arm"


@pytest.fixture(scope="module")
def bench() -> Workbench:
    return Workbench(seed=0)


def tracking(bench: Workbench, arm: SimArmController) -> tuple[np.ndarray, ...]:
    """Each joint actuator's feed-forward lead and control range, from the model."""
    kind = bench.mujoco.mjtObj.mjOBJ_ACTUATOR
    ids = [
        int(bench.mujoco.mj_name2id(bench.model, kind, f"{arm.name}_joint_{k}"))
        for k in range(1, 6)
    ]
    model = bench.model
    lead = -model.actuator_biasprm[ids, 2] / model.actuator_gainprm[ids, 0]
    low, high = model.actuator_ctrlrange[ids].T
    return np.array(ids), lead, low, high


def expected(
    command: CommandState, t: float, lead: np.ndarray, low: np.ndarray, high: np.ndarray
) -> np.ndarray:
    position, velocity = command.reference(t)
    return np.asarray((position + lead * velocity).clip(low, high))


def test_profile_of_many_times_is_that_of_each_time() -> None:
    command = CommandState(0.37, np.zeros(5), np.ones(5), 1.7, 0.0, 0.0)
    times = 0.37 + np.random.default_rng(1).random(200) * 1.7
    s, ds = command.profile(times)
    for k, t in enumerate(times.tolist()):
        one = command.profile(t)
        assert (s[k].tobytes(), ds[k].tobytes()) == (
            np.float64(one[0]).tobytes(),
            np.float64(one[1]).tobytes(),
        )


def test_planned_values_are_bit_for_bit_those_of_each_step(bench: Workbench) -> None:
    rng = np.random.default_rng(7)
    arm = bench.arm(ARM)
    ids, lead, low, high = tracking(bench, arm)
    timestep = float(bench.model.opt.timestep)
    for trial in range(20):
        start = rng.uniform(low - 0.3, high + 0.3)  # beyond the range too: clipped
        target = rng.uniform(low - 0.3, high + 0.3)
        if trial % 4 == 0:  # ties with the bounds, and zeros of either sign
            start[:2] = low[:2]
            target[2:4] = [-0.0, 0.0]
        t0 = float(rng.uniform(0.0, 3.0)) if trial % 5 else 0.0
        duration = float(rng.uniform(0.05, 0.5))
        arm.command = CommandState(t0, start, target, duration, arm.gripper_target, 0.0)
        t = t0
        for _ in range(PLANNED_STEPS + 30):  # past the plan's end and the trajectory's
            arm.apply_control(t)
            want = expected(arm.command, t, lead, low, high)
            assert bench.data.ctrl[ids].tobytes() == want.tobytes(), (trial, t)
            t += timestep


def test_a_trajectory_changed_in_place_is_replanned(bench: Workbench) -> None:
    arm = bench.arm(ARM)
    ids, lead, low, high = tracking(bench, arm)
    rest = np.array(layout.REST_POSE)
    bent = rest + np.array([0.3, 0.3, -0.3, 0.3, 0.3])
    command = CommandState(0.0, rest.copy(), bent, 1.0, 0.0, 0.0)
    arm.command = command
    timestep = float(bench.model.opt.timestep)
    arm.apply_control(0.5)
    command.target[0] += 0.1  # the same arrays, other numbers
    command.duration = 2.0
    for t in (0.5, 0.5 + timestep):
        arm.apply_control(t)
        assert bench.data.ctrl[ids].tobytes() == expected(command, t, lead, low, high).tobytes()


def test_a_trajectory_of_other_floats_is_not_planned_in_float64(bench: Workbench) -> None:
    arm = bench.arm(ARM)
    ids, lead, low, high = tracking(bench, arm)
    rest = np.array(layout.REST_POSE, dtype=np.float32)
    target = rest + np.float32(0.3)
    arm.command = CommandState(0.0, rest, target, 1.0, 0.0, 0.0)  # type: ignore[arg-type]
    for t in (0.25, 0.252):
        arm.apply_control(t)
        want = expected(arm.command, t, lead, low, high)
        assert np.array_equal(bench.data.ctrl[ids], want)
