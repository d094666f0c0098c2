"""A RemoteArm takes commands exactly as the simulated arm it mirrors: the same answers and
the same command state, to the bit (what makes a distributed episode the embedded one)."""

from __future__ import annotations

import json
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.robot.command_state import CommandState
from cobench.robot.youbot import YOUBOT_ARM
from cobench.runtime.clock import stamp_seconds
from cobench.runtime.distributed import RemoteArm, arm_state
from cobench.sim.workbench import Workbench

finite = st.floats(-1e3, 1e3, allow_nan=False)


@given(
    t0=finite,
    start=st.lists(finite, min_size=5, max_size=5),
    target=st.lists(finite, min_size=5, max_size=5),
    duration=st.floats(0, 100),
    gripper=st.floats(0, 0.0115),
    setpoint=st.floats(0, 0.0115),
)
def test_a_command_state_survives_json_to_the_bit(
    t0: float,
    start: list[float],
    target: list[float],
    duration: float,
    gripper: float,
    setpoint: float,
) -> None:
    state = CommandState(t0, np.array(start), np.array(target), duration, gripper, setpoint)
    back = CommandState.from_dict(json.loads(json.dumps(state.to_dict())))
    assert back.to_dict() == state.to_dict()
    for t in (t0, t0 + duration / 2, t0 + duration + 1):
        assert np.array_equal(back.setpoint(t), state.setpoint(t))


@pytest.mark.parametrize(
    "broken",
    [
        {},
        {
            "t0": 0.0,
            "start": [0.0] * 5,
            "target": [0.0] * 4,
            "duration": 1.0,
            "gripper_target": 0.0,
            "finger_setpoint": 0.0,
        },
        {
            "t0": float("nan"),
            "start": [0.0] * 5,
            "target": [0.0] * 5,
            "duration": 1.0,
            "gripper_target": 0.0,
            "finger_setpoint": 0.0,
        },
    ],
)
def test_a_malformed_command_state_is_refused(broken: dict[str, object]) -> None:
    with pytest.raises(ValueError, match="command state"):
        CommandState.from_dict(broken)


@given(st.floats(0, 1e6, allow_nan=False))
def test_a_stamp_rounds_once(t: float) -> None:
    once = stamp_seconds(t)
    assert stamp_seconds(once) == once
    assert abs(once - t) <= 1e-9 * max(1.0, t)


@pytest.fixture(scope="module")
def bench() -> Iterator[Workbench]:
    bench = Workbench(seed=0)
    yield bench
    bench.close()


@settings(max_examples=15, deadline=None)
@given(
    commands=st.lists(
        st.tuples(
            st.sampled_from(["joints", "gripper", "stop", "wait"]),
            st.lists(st.floats(0.0, 1.0), min_size=5, max_size=5),
            st.floats(0.0, 2.0),
        ),
        min_size=1,
        max_size=6,
    )
)
def test_a_remote_arm_commands_as_the_simulated_arm(
    bench: Workbench, commands: list[tuple[str, list[float], float]]
) -> None:
    bench.reset(seed=0)
    sim = bench.arm("left_arm")
    remote = RemoteArm("left_arm")
    low, high = np.array(YOUBOT_ARM.lower), np.array(YOUBOT_ARM.upper)
    for kind, fractions, seconds in commands:
        remote.sync(json_roundtrip(arm_state(sim, bench.time)))
        assert remote.is_moving() == sim.is_moving()
        assert remote.is_commanded() == sim.is_commanded()
        assert np.array_equal(remote.joint_positions(), sim.joint_positions())
        q = low + np.array(fractions) * (high - low)
        width = fractions[0] * YOUBOT_ARM.finger_max
        for arm in (sim, remote):
            if kind == "joints":
                arm.command_joints(q, seconds)
            elif kind == "gripper":
                arm.command_gripper(width)
            elif kind == "stop":
                arm.stop()
        assert remote.command.to_dict() == sim.command.to_dict()
        assert remote.is_moving() == sim.is_moving()
        sim.command = CommandState.from_dict(remote.command.to_dict())  # as the sim node does
        bench.step(0.01 + seconds / 4)


def json_roundtrip(state):  # type: ignore[no-untyped-def]
    import msgspec

    return msgspec.json.decode(msgspec.json.encode(state), type=type(state))


def test_a_remote_arm_refuses_a_malformed_state() -> None:
    remote = RemoteArm("left_arm")
    bench = Workbench(seed=0)
    try:
        good = arm_state(bench.arm("right_arm"), bench.time)
    finally:
        bench.close()
    bad = type(good)(
        q=[0.0] * 4, gripper=0.0, settling=False, tcp=[0.0] * 3, command=good.command, now=0.0
    )
    with pytest.raises(ValueError, match="5 finite joint angles"):
        remote.sync(bad)
    assert not remote.synced
