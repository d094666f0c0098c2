"""Skill execution on a fake arm in explicit time: keyframe order, speed-limited durations, the
gripper, pause/resume/abort, events, object-relative keyframes through a solver, failures,
and the instructor's staged demonstrations."""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence

import numpy as np
import pytest

from cobench.robot.controller import (
    FakeArmController,
    GripperCommand,
    JointCommand,
    StopCommand,
    max_joint_speed_duration,
)
from cobench.robot.youbot import YOUBOT_ARM
from cobench.skills.executor import (
    ExecutionState,
    ExecutorError,
    SkillExecutor,
    check_playable,
    staged_demonstration,
)
from cobench.skills.features import arm_features, relative_features, retarget
from cobench.skills.model import Skill, SkillError, SkillState, Transition
from cobench.skills.trainer import record_execution

ARM = "left_arm"
JOINTS = arm_features(ARM, fingers=False)
FINGERS = (f"{ARM}_finger_l", f"{ARM}_finger_r")
CANDLE = YOUBOT_ARM.candle
POSES = (
    (2.9, 1.0, -1.5, 2.0, 2.9),
    (2.5, 1.2, -1.8, 1.8, 2.9),
    (2.2, 1.5, -2.0, 1.6, 2.0),
)
DT = 0.01


def chain(
    values: Sequence[Mapping[str, float]],
    features: Sequence[str] = (*JOINTS, *FINGERS),
    goal: bool = True,
    reference: str | None = None,
    extras: Sequence[Mapping[str, object]] | None = None,
) -> Skill:
    """A skill whose states ``s0 .. sn`` follow each other."""
    states = {
        f"s{k}": SkillState(f"s{k}", v, extras=extras[k] if extras else {})
        for k, v in enumerate(values)
    }
    ids = list(states)
    return Skill(
        "test",
        tuple(features),
        states,
        tuple(Transition(a, b) for a, b in itertools.pairwise(ids)),
        (ids[0],),
        (ids[-1],) if goal else (),
        reference=reference,
    )


def joints(q: Sequence[float], gripper: float | None = None) -> dict[str, float]:
    out = dict(zip(JOINTS, q, strict=True))
    if gripper is not None:
        out.update(dict.fromkeys(FINGERS, gripper))
    return out


def run(executor: SkillExecutor, arm: FakeArmController, limit: float = 120.0) -> None:
    """Tick until the execution ends."""
    while executor.active and arm.time < limit:
        arm.advance(DT)
        executor.update(arm.time)


def test_a_skill_plays_its_keyframes_in_order_at_the_joint_speed_limits() -> None:
    arm = FakeArmController()
    skill = chain([joints(q) for q in POSES], features=JOINTS)
    executor = SkillExecutor(arm)
    assert executor.state is ExecutionState.IDLE
    executor.start(skill, arm.time)
    assert executor.state is ExecutionState.RUNNING
    run(executor, arm)
    assert executor.state is ExecutionState.DONE
    moves = [c for c in arm.commands if isinstance(c, JointCommand)]
    previous = np.array(CANDLE)
    expected_time = 0.0
    for move, q in zip(moves, POSES, strict=True):
        assert np.array_equal(move.q, q)
        duration = max_joint_speed_duration(previous, q)
        assert move.duration == pytest.approx(duration)
        assert move.effective == pytest.approx(duration), "never faster than the limits allow"
        expected_time += duration
        previous = np.array(q)
    assert np.allclose(arm.joint_positions(), POSES[-1])
    assert [(e.kind, e.keyframe, e.state_id) for e in executor.events] == [
        ("keyframe", 0, "s0"),
        ("keyframe", 1, "s1"),
        ("keyframe", 2, "s2"),
        ("done", None, None),
    ]
    assert executor.events[-1].t == pytest.approx(expected_time, abs=2 * DT)
    assert executor.visited == ("s0", "s1", "s2")
    assert executor.index == 3
    reinforced = record_execution(skill, executor.visited)
    assert [e.count for e in reinforced.transitions] == [2.0, 2.0]


def test_speed_scales_the_durations() -> None:
    arm = FakeArmController()
    executor = SkillExecutor(arm, speed=0.5)
    executor.start(chain([joints(POSES[0])], features=JOINTS), arm.time)
    (move,) = [c for c in arm.commands if isinstance(c, JointCommand)]
    assert move.duration == pytest.approx(2 * max_joint_speed_duration(CANDLE, POSES[0]))
    with pytest.raises(ValueError, match="speed"):
        SkillExecutor(arm, speed=1.5)


def test_the_gripper_moves_with_the_keyframe_and_is_waited_for() -> None:
    arm = FakeArmController(q0=POSES[0], gripper0=YOUBOT_ARM.finger_max)
    skill = chain([joints(POSES[0], YOUBOT_ARM.finger_max), joints(POSES[0], 0.0)])
    executor = SkillExecutor(arm, gripper_settle=0.2)
    executor.start(skill, arm.time)
    run(executor, arm)
    assert executor.state is ExecutionState.DONE
    grips = [c for c in arm.commands if isinstance(c, GripperCommand)]
    assert [g.width for g in grips] == [YOUBOT_ARM.finger_max, 0.0]
    stroke = YOUBOT_ARM.finger_max / YOUBOT_ARM.finger_velocity
    assert executor.events[1].t == pytest.approx(stroke + 0.2, abs=2 * DT)
    assert arm.gripper() == 0.0


def test_the_mean_finger_value_is_commanded() -> None:
    arm = FakeArmController()
    skill = chain([{FINGERS[0]: 0.002, FINGERS[1]: 0.004}], features=FINGERS)
    SkillExecutor(arm).start(skill, 0.0)
    assert [c.width for c in arm.commands if isinstance(c, GripperCommand)] == [0.003]


def test_joints_a_skill_does_not_track_stay_where_they_are() -> None:
    arm = FakeArmController(q0=POSES[0])
    skill = chain([{f"{ARM}_joint_5": 1.0}], features=(f"{ARM}_joint_5",))
    executor = SkillExecutor(arm)
    executor.start(skill, 0.0)
    run(executor, arm)
    assert np.allclose(arm.joint_positions(), (*POSES[0][:4], 1.0))


def test_pause_stops_the_arm_and_resume_goes_on_to_the_same_keyframe() -> None:
    arm = FakeArmController()
    skill = chain([joints(q) for q in POSES], features=JOINTS)
    executor = SkillExecutor(arm)
    executor.start(skill, arm.time)
    arm.advance(0.2)
    executor.update(arm.time)
    executor.pause()
    assert executor.state is ExecutionState.PAUSED
    assert isinstance(arm.commands[-1], StopCommand)
    held = arm.joint_positions()
    for _ in range(100):
        arm.advance(DT)
        assert executor.update(arm.time) is ExecutionState.PAUSED
    assert np.array_equal(arm.joint_positions(), held), "a paused arm stays put"
    executor.resume(arm.time)
    resumed = arm.commands[-1]
    assert isinstance(resumed, JointCommand)
    assert np.array_equal(resumed.q, POSES[0])
    assert resumed.duration == pytest.approx(max_joint_speed_duration(held, POSES[0]))
    run(executor, arm)
    assert executor.state is ExecutionState.DONE
    kinds = [(e.kind, e.keyframe) for e in executor.events]
    assert kinds == [
        ("paused", 0),
        ("resumed", 0),
        ("keyframe", 0),
        ("keyframe", 1),
        ("keyframe", 2),
        ("done", None),
    ]
    assert executor.events[0].t == pytest.approx(0.2)
    assert executor.events[1].t == pytest.approx(1.2)


def test_abort_stops_the_arm_for_good() -> None:
    arm = FakeArmController()
    executor = SkillExecutor(arm)
    executor.start(chain([joints(q) for q in POSES], features=JOINTS), arm.time)
    run_until = 0.5
    while arm.time < run_until:
        arm.advance(DT)
        executor.update(arm.time)
    executor.abort(arm.time)
    assert executor.state is ExecutionState.ABORTED
    assert isinstance(arm.commands[-1], StopCommand)
    sent = len(arm.commands)
    for _ in range(500):
        arm.advance(DT)
        executor.update(arm.time)
    assert len(arm.commands) == sent
    assert executor.events[-1].kind == "aborted"
    assert executor.events[-1].t == pytest.approx(run_until, abs=DT)
    assert not executor.active


def test_calls_out_of_order_are_refused() -> None:
    arm = FakeArmController()
    executor = SkillExecutor(arm)
    skill = chain([joints(POSES[0])], features=JOINTS)
    with pytest.raises(ExecutorError, match="cannot pause: the executor is idle"):
        executor.pause()
    with pytest.raises(ExecutorError, match="cannot resume"):
        executor.resume()
    with pytest.raises(ExecutorError, match="cannot abort"):
        executor.abort()
    arm.advance(1.0)
    executor.start(skill, arm.time)
    with pytest.raises(ExecutorError, match="already playing"):
        executor.start(skill, arm.time)
    with pytest.raises(ExecutorError, match="cannot resume: the executor is running"):
        executor.resume()
    with pytest.raises(ValueError, match="backwards"):
        executor.update(0.5)
    with pytest.raises(ValueError, match="finite"):
        executor.update(float("nan"))
    assert executor.state is ExecutionState.RUNNING
    run(executor, arm)
    executor.start(skill, arm.time)  # a finished executor plays again
    assert executor.state is ExecutionState.RUNNING


def test_skills_that_cannot_play_are_refused_before_anything_moves() -> None:
    arm = FakeArmController()
    executor = SkillExecutor(arm)
    beyond = chain([joints((2.9, 3.0, -1.0, 1.0, 1.0), gripper=0.02)])
    with pytest.raises(SkillError, match=r"left_arm_joint_2 = 3 rad is outside .*\[0, 2.705\]"):
        executor.start(beyond, 0.0)
    assert check_playable(beyond) == [
        "state s0: left_arm_joint_2 = 3 rad is outside the joint limits [0, 2.705]",
        "state s0: left_arm_finger_l = 0.02 m is outside [0, 0.0115] m",
        "state s0: left_arm_finger_r = 0.02 m is outside [0, 0.0115] m",
    ]
    relative = chain(
        [{**joints(POSES[0]), **dict.fromkeys(relative_features("cup"), 0.0)}],
        features=(*JOINTS, *relative_features("cup")),
        reference="cup",
    )
    with pytest.raises(SkillError, match="relative to 'cup': the executor needs a world"):
        executor.start(relative, 0.0)
    with pytest.raises(KeyError, match="no state 'nope'"):
        executor.start(beyond, 0.0, keyframes=["nope"])
    unstarted = Skill("lost", JOINTS, {"a": SkillState("a", joints(POSES[0]))})
    with pytest.raises(SkillError, match="no initiate state"):
        executor.start(unstarted, 0.0)
    other_arm = retarget(chain([joints(POSES[0])], features=JOINTS), "right_arm")
    with pytest.raises(SkillError, match="drives 'right_arm'"):
        SkillExecutor(arm, arm=ARM).start(other_arm, 0.0)
    assert arm.commands == []
    assert executor.state is ExecutionState.IDLE
    SkillExecutor(arm, arm="right_arm").start(other_arm, 0.0)  # given the arm, it plays
    assert len(arm.commands) == 1


def test_an_empty_keyframe_sequence_is_done_at_once() -> None:
    arm = FakeArmController()
    executor = SkillExecutor(arm)
    executor.start(chain([joints(POSES[0])], features=JOINTS), 2.0, keyframes=())
    assert executor.state is ExecutionState.DONE
    assert [(e.t, e.kind) for e in executor.events] == [(2.0, "done")]
    assert arm.commands == []


# -- object-relative keyframes ------------------------------------------------------------


class Objects:
    def __init__(self, **positions: tuple[float, float, float]) -> None:
        self.positions = {k: np.array(v, dtype=float) for k, v in positions.items()}

    def object_position(self, name: str) -> np.ndarray:
        return self.positions[name]


class FakeSolver:
    """Records each call; answers with the seed with joint 1 set to the target's x."""

    def __init__(self, fail_beyond: float = np.inf) -> None:
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []
        self.fail_beyond = fail_beyond

    def __call__(self, point: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        self.calls.append((np.array(point), np.array(seed)))
        if point[0] > self.fail_beyond:
            return None
        q = np.array(seed)
        q[0] = 2.0 + point[0]
        return q


def relative_skill() -> Skill:
    features = (*JOINTS, *FINGERS, *relative_features("cup"))
    offset = dict(zip(relative_features("cup"), (0.0, 0.0, 0.1), strict=True))
    return chain(
        [
            {**joints(POSES[0], 0.01), **offset},
            {**joints(POSES[1], 0.0), **offset},
            joints(POSES[2]),
        ],
        features=features,
        reference="cup",
        extras=[{}, {"reference": "cup"}, {"reference": None}],
    )


def test_object_relative_keyframes_go_where_the_object_is_now() -> None:
    arm = FakeArmController()
    world = Objects(cup=(0.3, 0.0, 0.05))
    solve = FakeSolver()
    executor = SkillExecutor(arm, world=world, solve=solve)
    executor.start(relative_skill(), 0.0)
    world.positions["cup"] = np.array([0.5, 0.1, 0.05])  # the cup moves during the first move
    run(executor, arm)
    assert executor.state is ExecutionState.DONE
    (p0, seed0), (p1, seed1) = solve.calls  # the joints-only keyframe needs no IK
    assert p0 == pytest.approx([0.3, 0.0, 0.15])
    assert p1 == pytest.approx([0.5, 0.1, 0.15]), "each keyframe looks up the object anew"
    assert np.array_equal(seed0, POSES[0])
    assert np.array_equal(seed1, POSES[1])
    moves = [c.q for c in arm.commands if isinstance(c, JointCommand)]
    assert moves[0][0] == pytest.approx(2.3)
    assert moves[1][0] == pytest.approx(2.5)
    assert np.array_equal(moves[2], POSES[2])


def test_no_ik_solution_fails_the_execution_with_the_reason() -> None:
    arm = FakeArmController()
    world = Objects(cup=(0.3, 0.0, 0.05))
    executor = SkillExecutor(arm, world=world, solve=FakeSolver(fail_beyond=0.4))
    executor.start(relative_skill(), 0.0)
    world.positions["cup"] = np.array([0.6, 0.0, 0.05])
    run(executor, arm)
    assert executor.state is ExecutionState.FAILED
    assert "keyframe 1 (s1): no joint angles put the TCP at [0.6, 0.0, 0.15]" in executor.reason
    assert "cup" in executor.reason
    last = executor.events[-1]
    assert (last.kind, last.keyframe, last.state_id) == ("failed", 1, "s1")
    assert last.reason == executor.reason
    assert isinstance(arm.commands[-1], StopCommand)
    assert executor.visited == ("s0",)


def test_an_object_the_world_lacks_fails_the_execution() -> None:
    arm = FakeArmController()
    executor = SkillExecutor(arm, world=Objects(), solve=FakeSolver())
    executor.start(relative_skill(), 0.0)
    assert executor.state is ExecutionState.FAILED
    assert "the world has no 'cup'" in executor.reason


# -- arms that do not get there -----------------------------------------------------------


class Blocked(FakeArmController):
    """Stops half way to every target (an obstacle)."""

    def command_joints(self, q: object, duration: float) -> None:
        target = np.asarray(q, dtype=float)
        super().command_joints(self.joint_positions() + (target - self.joint_positions()) / 2, 0)


class Restless(FakeArmController):
    """Never settles."""

    def is_moving(self) -> bool:
        return True


def test_an_arm_that_stops_short_fails_the_keyframe() -> None:
    arm = Blocked()
    executor = SkillExecutor(arm)
    executor.start(chain([joints(POSES[2])], features=JOINTS), 0.0)
    run(executor, arm)
    assert executor.state is ExecutionState.FAILED
    assert "stopped" in executor.reason
    assert "blocked" in executor.reason
    lenient = SkillExecutor(Blocked(), reach_tolerance=None)
    lenient.start(chain([joints(POSES[2])], features=JOINTS), 0.0)
    run(lenient, lenient.controller)  # type: ignore[arg-type]
    assert lenient.state is ExecutionState.DONE


def test_an_arm_that_never_arrives_fails_in_time() -> None:
    arm = Restless()
    executor = SkillExecutor(arm, patience=2.0)
    executor.start(chain([joints(POSES[0])], features=JOINTS), 0.0)
    duration = max_joint_speed_duration(CANDLE, POSES[0])
    run(executor, arm)
    assert executor.state is ExecutionState.FAILED
    assert "not reached in time" in executor.reason
    assert executor.events[-1].t == pytest.approx(2 * duration + 2.0, abs=2 * DT)


# -- staged demonstrations ----------------------------------------------------------------


def five_keyframes() -> Skill:
    return chain([joints((2.0 + 0.1 * k, 1.0, -1.5, 2.0, 2.9)) for k in range(5)], JOINTS)


@pytest.mark.parametrize(
    ("repetitions", "expected"),
    [
        (0, ()),
        (1, ("s0",)),
        (2, ("s0", "s1", "s0")),
        (3, ("s0", "s1", "s2", "s1", "s0")),
        (4, ("s0", "s1", "s2", "s3", "s2", "s1", "s0")),
        (5, ("s0", "s1", "s2", "s3", "s2", "s1", "s0")),  # s4 is the goal: never staged
        (9, ("s0", "s1", "s2", "s3", "s2", "s1", "s0")),
    ],
)
def test_staged_demonstration_goes_forward_then_back_to_the_start(
    repetitions: int, expected: tuple[str, ...]
) -> None:
    assert staged_demonstration(five_keyframes(), repetitions) == expected


def test_staged_demonstration_without_a_goal_stages_every_state() -> None:
    skill = chain([joints(q) for q in POSES], JOINTS, goal=False)
    assert staged_demonstration(skill, 3) == ("s0", "s1", "s2", "s1", "s0")
    with pytest.raises(ValueError, match="repetitions"):
        staged_demonstration(skill, -1)


@pytest.mark.parametrize("repetitions", range(6))
def test_the_executor_plays_a_staged_demonstration(repetitions: int) -> None:
    arm = FakeArmController()
    skill = five_keyframes()
    sequence = staged_demonstration(skill, repetitions)
    executor = SkillExecutor(arm)
    executor.start(skill, 0.0, keyframes=sequence)
    run(executor, arm)
    assert executor.state is ExecutionState.DONE
    assert executor.visited == sequence
    if sequence:
        start = [skill.state("s0").values[j] for j in JOINTS]
        assert np.allclose(arm.joint_positions(), start), "back where it started"


class _BrokenArm(FakeArmController):
    """A driver that loses its connection: every joint command raises."""

    def command_joints(self, q: object, duration: float) -> None:
        raise RuntimeError("youBot driver: EtherCAT link down")


def test_a_controller_that_raises_fails_the_execution_and_stops_the_arm() -> None:
    arm = _BrokenArm()
    executor = SkillExecutor(arm)
    with pytest.raises(RuntimeError, match="EtherCAT"):
        executor.start(chain([joints(q) for q in POSES], features=JOINTS), arm.time)
    assert executor.state is ExecutionState.FAILED
    assert not executor.active
    assert "controller raised" in executor.reason
    assert [e.kind for e in executor.events] == ["failed"]
