"""Kinesthetic training: keyframes from an arm (and a world), the skill graph a demonstration
makes, merging demonstrations into an existing skill, execution reinforcement, misuse."""

from __future__ import annotations

import numpy as np
import pytest

from cobench.robot.controller import FakeArmController
from cobench.robot.kinematics import end_effector_position
from cobench.robot.youbot import YOUBOT_ARM
from cobench.skills.features import (
    arm_features,
    parse_feature,
    read_arm_values,
    relative_features,
    retarget,
    state_reference,
)
from cobench.skills.model import Skill, SkillError, SkillState
from cobench.skills.trainer import (
    KinestheticTrainer,
    Nearness,
    TrainerError,
    near,
    record_execution,
)

ARM = "left_arm"
JOINTS = arm_features(ARM)
POSES = (
    (2.9, 1.0, -1.5, 2.0, 2.9),
    (2.5, 1.2, -1.8, 1.8, 2.9),
    (2.2, 1.5, -2.0, 1.6, 2.0),
)


class Objects:
    """A world of fixed object positions."""

    def __init__(self, **positions: tuple[float, float, float]) -> None:
        self.positions = {k: np.array(v) for k, v in positions.items()}

    def object_position(self, name: str) -> np.ndarray:
        return self.positions[name]


def pose(arm: FakeArmController, q: tuple[float, ...], gripper: float | None = None) -> None:
    """Move the fake arm to ``q`` (and the gripper to ``gripper``) and let it arrive."""
    arm.command_joints(q, 0.0)
    if gripper is not None:
        arm.command_gripper(gripper)
    arm.advance(10.0)
    assert not arm.is_moving()


def demonstrate(
    trainer: KinestheticTrainer,
    arm: FakeArmController,
    poses: tuple[tuple[float, ...], ...],
    existing: Skill | None = None,
    name: str = "wave",
) -> Skill:
    trainer.start(name, None if existing else JOINTS, existing=existing)
    for q in poses:
        pose(arm, q)
        trainer.set_keyframe()
    return trainer.finish()


@pytest.fixture
def arm() -> FakeArmController:
    return FakeArmController()


def test_a_demonstration_makes_a_chain_from_an_initiate_to_a_goal_state(
    arm: FakeArmController,
) -> None:
    trainer = KinestheticTrainer(arm)
    trainer.start("wave", JOINTS)
    assert trainer.training
    for k, q in enumerate(POSES):
        pose(arm, q, gripper=0.002 * k)
        state = trainer.set_keyframe()
        assert state.values[f"{ARM}_joint_3"] == q[2]
        assert state.values[f"{ARM}_finger_l"] == state.values[f"{ARM}_finger_r"] == 0.002 * k
        assert state.end_effector == pytest.approx(end_effector_position(q))
        assert state.extras["reference"] is None
    skill = trainer.finish()
    assert not trainer.training
    ids = list(skill.states)
    assert len(ids) == 3
    assert skill.features == JOINTS
    assert skill.initiate_states == (ids[0],)
    assert skill.goal_states == (ids[2],)
    assert [(e.source, e.target, e.count) for e in skill.transitions] == [
        (ids[0], ids[1], 1.0),
        (ids[1], ids[2], 1.0),
    ]
    assert skill.path() == tuple(ids)


def test_finish_without_a_goal_and_a_single_keyframe(arm: FakeArmController) -> None:
    trainer = KinestheticTrainer(arm)
    trainer.start("hold", JOINTS)
    trainer.set_keyframe()
    skill = trainer.finish(goal=False)
    (sid,) = skill.states
    assert skill.initiate_states == (sid,)
    assert skill.goal_states == ()
    assert skill.transitions == ()
    assert skill.path() == (sid,)


def test_object_relative_keyframes_record_the_tcp_from_their_reference(
    arm: FakeArmController,
) -> None:
    world = Objects(cup=(0.1, -0.2, 0.05), box=(0.3, 0.0, 0.0))
    features = (*JOINTS, *relative_features("cup"), *relative_features("box"))
    trainer = KinestheticTrainer(arm, world)
    trainer.start("serve", features, reference="cup")
    pose(arm, POSES[0])
    first = trainer.set_keyframe()  # the skill's default: the cup
    pose(arm, POSES[1])
    second = trainer.set_keyframe(reference="box")
    third = trainer.set_keyframe(reference=None)  # joints only
    skill = trainer.finish()
    tcp0 = end_effector_position(POSES[0])
    assert [first.values[n] for n in relative_features("cup")] == pytest.approx(
        tcp0 - world.positions["cup"]
    )
    assert not any(n in first.values for n in relative_features("box"))
    tcp1 = end_effector_position(POSES[1])
    assert [second.values[n] for n in relative_features("box")] == pytest.approx(
        tcp1 - world.positions["box"]
    )
    assert set(third.values) == set(JOINTS)
    assert skill.reference == "cup"
    assert [state_reference(skill, skill.state(s)) for s in skill.path()] == ["cup", "box", None]
    assert [dict(skill.state(s).extras) for s in skill.path()] == [
        {"reference": "cup"},
        {"reference": "box"},
        {"reference": None},
    ]


def test_an_end_effector_source_replaces_the_controllers(arm: FakeArmController) -> None:
    world = Objects(cup=(0.0, 0.0, 0.0))
    trainer = KinestheticTrainer(arm, world, end_effector=lambda: (1.0, 2.0, 3.0))
    trainer.start("touch", (*JOINTS, *relative_features("cup")), reference="cup")
    state = trainer.set_keyframe()
    assert state.end_effector == (1.0, 2.0, 3.0)
    assert [state.values[n] for n in relative_features("cup")] == [1.0, 2.0, 3.0]


def test_undo_removes_the_last_keyframe(arm: FakeArmController) -> None:
    trainer = KinestheticTrainer(arm)
    trainer.start("wave", JOINTS)
    pose(arm, POSES[0])
    kept = trainer.set_keyframe()
    pose(arm, POSES[1])
    dropped = trainer.set_keyframe()
    assert trainer.undo() == dropped
    assert trainer.keyframes == (kept,)
    pose(arm, POSES[2])
    trainer.set_keyframe()
    skill = trainer.finish()
    assert [skill.state(s).values[f"{ARM}_joint_1"] for s in skill.path()] == [2.9, 2.2]


def test_cancel_discards_the_demonstration(arm: FakeArmController) -> None:
    trainer = KinestheticTrainer(arm)
    trainer.cancel()  # nothing under way: nothing happens
    trainer.start("wave", JOINTS)
    trainer.set_keyframe()
    trainer.cancel()
    assert not trainer.training
    assert trainer.keyframes == ()
    with pytest.raises(TrainerError, match="start"):
        trainer.finish()


def test_calls_out_of_order_fail_and_change_nothing(arm: FakeArmController) -> None:
    trainer = KinestheticTrainer(arm)
    with pytest.raises(TrainerError, match=r"no skill is being trained; call start\(\) first"):
        trainer.set_keyframe()
    with pytest.raises(TrainerError, match="start"):
        trainer.undo()
    with pytest.raises(TrainerError, match="start"):
        trainer.finish()
    trainer.start("wave", JOINTS)
    with pytest.raises(TrainerError, match="no keyframes to finish"):
        trainer.finish()
    with pytest.raises(TrainerError, match="no keyframe to undo"):
        trainer.undo()
    with pytest.raises(TrainerError, match="already training 'wave'"):
        trainer.start("other", JOINTS)
    assert trainer.training  # the failed calls left the session as it was
    trainer.set_keyframe()
    assert len(trainer.finish().states) == 1


@pytest.mark.parametrize(
    ("features", "reference", "message"),
    [
        ((*JOINTS, "left_arm_elbow"), None, "unknown feature 'left_arm_elbow'"),
        (("left_arm_joint_6",), None, "unknown feature"),
        (("tcp_from_cup_w",), None, "unknown feature"),
        ((*JOINTS, "right_arm_joint_1"), None, "several arms"),
        ((*JOINTS, JOINTS[0]), None, "repeat"),
        ((), None, "at least one feature"),
        (JOINTS, "cup", r"needs the features \['tcp_from_cup_x'"),
    ],
)
def test_bad_features_and_references_are_refused(
    arm: FakeArmController, features: tuple[str, ...], reference: str | None, message: str
) -> None:
    trainer = KinestheticTrainer(arm, Objects(cup=(0, 0, 0)))
    with pytest.raises(SkillError, match=message):
        trainer.start("bad", features, reference=reference)
    assert not trainer.training


def test_a_reference_needs_a_world_and_its_features(arm: FakeArmController) -> None:
    blind = KinestheticTrainer(arm)
    with pytest.raises(SkillError, match="needs a World"):
        blind.start("touch", (*JOINTS, *relative_features("cup")), reference="cup")
    trainer = KinestheticTrainer(arm, Objects(cup=(0, 0, 0)))
    trainer.start("touch", (*JOINTS, *relative_features("cup")))
    with pytest.raises(SkillError, match="reference 'box' needs the features"):
        trainer.set_keyframe(reference="box")
    trainer.cancel()
    trainer.start("touch", (*JOINTS, *relative_features("mug")))
    with pytest.raises(KeyError, match="mug"):
        trainer.set_keyframe(reference="mug")
    assert trainer.keyframes == ()


def test_a_keyframe_that_would_record_nothing_is_refused(arm: FakeArmController) -> None:
    trainer = KinestheticTrainer(arm, Objects(cup=(0, 0, 0)))
    trainer.start("relative_only", relative_features("cup"))
    with pytest.raises(SkillError, match="records nothing"):
        trainer.set_keyframe(reference=None)
    assert trainer.set_keyframe(reference="cup").values


class BeyondTheStops:
    """A controller whose measured angles overshoot the limits a little (a soft joint stop)."""

    def __init__(self) -> None:
        self.inner = FakeArmController()

    def joint_positions(self) -> np.ndarray:
        return np.array([-1e-6, 2.705 + 1e-6, 1e-6, 1.0, 1.0])

    def gripper(self) -> float:
        return YOUBOT_ARM.finger_max + 1e-7

    def __getattr__(self, name: str) -> object:
        return getattr(self.inner, name)


def test_keyframes_are_clipped_into_the_limits() -> None:
    trainer = KinestheticTrainer(BeyondTheStops())  # type: ignore[arg-type]
    trainer.start("stops", JOINTS)
    values = trainer.set_keyframe().values
    assert values[f"{ARM}_joint_1"] == 0.0
    assert values[f"{ARM}_joint_2"] == 2.705
    assert values[f"{ARM}_joint_3"] == 0.0
    assert values[f"{ARM}_finger_l"] == YOUBOT_ARM.finger_max


def test_a_second_demonstration_reuses_near_states_and_adds_the_others(
    arm: FakeArmController,
) -> None:
    trainer = KinestheticTrainer(arm)
    first = demonstrate(trainer, arm, POSES)
    a1, a2, a3 = first.path()
    nudged = tuple(v + 0.04 for v in POSES[0])  # within 0.05 rad of the first keyframe
    detour = (2.6, 0.8, -1.0, 1.0, 1.0)
    second = demonstrate(trainer, arm, (nudged, detour, POSES[2]), existing=first)
    assert len(second.states) == 4
    (b2,) = set(second.states) - set(first.states)
    assert second.state(a1) == first.state(a1), "a reused state keeps its values"
    edges = {(e.source, e.target): e.count for e in second.transitions}
    assert edges == {(a1, a2): 1.0, (a2, a3): 1.0, (a1, b2): 1.0, (b2, a3): 1.0}
    assert second.initiate_states == (a1,)
    assert second.goal_states == (a3,)
    third = demonstrate(trainer, arm, (POSES[0], detour, POSES[2]), existing=second)
    assert len(third.states) == 4
    assert {(e.source, e.target): e.count for e in third.transitions}[(a1, b2)] == 2.0
    assert third.path() == (a1, b2, a3), "the more often shown way is the most probable"


def test_a_keyframe_beyond_the_tolerance_is_a_new_state(arm: FakeArmController) -> None:
    trainer = KinestheticTrainer(arm)
    first = demonstrate(trainer, arm, POSES[:1])
    far = tuple(v + 0.06 for v in POSES[0])
    assert len(demonstrate(trainer, arm, (far,), existing=first).states) == 2
    loose = KinestheticTrainer(arm, nearness=Nearness(joint=0.1))
    assert len(demonstrate(loose, arm, (far,), existing=first).states) == 1
    strict = KinestheticTrainer(
        arm, nearness=Nearness(joint=0.1, per_feature={f"{ARM}_joint_3": 0.01})
    )
    assert len(demonstrate(strict, arm, (far,), existing=first).states) == 2


def test_nearness_needs_the_same_features() -> None:
    a = {"left_arm_joint_1": 1.0, "tcp_from_cup_x": 0.0}
    assert near(a, dict(a)) == 0.0
    assert near(a, {"left_arm_joint_1": 1.0}) is None
    assert near(a, {"left_arm_joint_1": 1.025, "tcp_from_cup_x": 0.0}) == pytest.approx(0.5)
    assert near(a, {"left_arm_joint_1": 1.0, "tcp_from_cup_x": 0.02}) is None
    with pytest.raises(ValueError, match="tolerance"):
        Nearness(joint=-1.0)


def test_a_demonstration_that_returns_to_its_start_makes_no_loop(
    arm: FakeArmController,
) -> None:
    trainer = KinestheticTrainer(arm)
    there_and_back = demonstrate(trainer, arm, (POSES[0], POSES[1], POSES[0]))
    assert len(there_and_back.states) == 3
    start, _, end = there_and_back.path()
    assert start != end
    again = demonstrate(trainer, arm, (POSES[0], POSES[1], POSES[0]), existing=there_and_back)
    assert len(again.states) == 3, "each existing state is reused once per demonstration"
    assert all(e.count == 2.0 for e in again.transitions)


def test_merging_checks_the_name_and_the_features(arm: FakeArmController) -> None:
    trainer = KinestheticTrainer(arm)
    skill = demonstrate(trainer, arm, POSES)
    with pytest.raises(SkillError, match="into skill 'wave'"):
        trainer.start("other", existing=skill)
    with pytest.raises(SkillError, match="cannot change them"):
        trainer.start("wave", JOINTS[:5], existing=skill)
    with pytest.raises(SkillError, match="give the features"):
        trainer.start("wave")
    trainer.start("wave", tuple(reversed(JOINTS)), existing=skill)  # the same set is fine
    trainer.cancel()


def test_record_execution_reinforces_the_edges_followed(arm: FakeArmController) -> None:
    skill = demonstrate(KinestheticTrainer(arm), arm, POSES)
    a, b, c = skill.path()
    played = record_execution(skill, (a, b, c))
    assert [e.count for e in played.transitions] == [2.0, 2.0]
    partial = record_execution(skill, (a, b), amount=0.5)
    assert [e.count for e in partial.transitions] == [1.5, 1.0]
    with pytest.raises(SkillError, match="unknown state 'nope'"):
        record_execution(skill, (a, "nope"))
    with pytest.raises(ValueError, match="amount"):
        record_execution(skill, (a, b), amount=0.0)


def test_feature_names_parse_and_retarget_to_the_other_arm() -> None:
    assert parse_feature("left_arm_joint_3").joint == 2
    assert parse_feature("right_arm_finger_r").side == "r"
    relative = parse_feature("tcp_from_blue_block_z")
    assert (relative.obj, relative.axis) == ("blue_block", 2)
    values = read_arm_values(JOINTS, [1, 2, 3, 4, 5], 0.01)
    assert values == {
        **{f"{ARM}_joint_{k}": float(k) for k in range(1, 6)},
        **dict.fromkeys((f"{ARM}_finger_l", f"{ARM}_finger_r"), 0.01),
    }
    state = SkillState("s", {**values, "tcp_from_cup_x": 0.1}, (0.0, 0.0, 0.0))
    skill = Skill("x", (*JOINTS, "tcp_from_cup_x"), {"s": state}, initiate_states=("s",))
    right = retarget(skill, "right_arm")
    assert right.features == (*arm_features("right_arm"), "tcp_from_cup_x")
    assert right.state("s").values["right_arm_joint_4"] == 4.0
    assert right.state("s").values["tcp_from_cup_x"] == 0.1
    assert right.state("s").end_effector is None
    assert retarget(skill, ARM) is skill
