"""The construction task's shipped skills in simulation: what they are, that the teaching script
makes them, and that playing them builds the structure, also with the blocks moved since
training."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cobench.robot.kinematics import tcp_pose
from cobench.scene import layout, predicates
from cobench.sim import reach
from cobench.sim.skill_world import BenchWorld, world_solver
from cobench.sim.workbench import Workbench
from cobench.skills.executor import ExecutionState, staged_demonstration
from cobench.skills.features import arm_features, feature_arm, state_reference
from cobench.skills.library import shipped_library
from cobench.skills.model import Skill

SCRIPT = Path(__file__).parents[2] / "tools" / "teach_construction_skills.py"


def _load_script() -> object:
    """The teaching script, loaded as a module from ``tools/`` (it is not part of the package)."""
    spec = importlib.util.spec_from_file_location("teach_construction_skills", SCRIPT)
    assert spec is not None, SCRIPT
    assert spec.loader is not None, SCRIPT
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


cs: Any = _load_script()

MOVE = 0.025
"""How far (m) a block is moved from where it was during training."""


@pytest.fixture(scope="module")
def skills() -> dict[str, Skill]:
    library = shipped_library()
    return {name: library.load(name) for name in cs.SKILL_NAMES}


def test_the_package_ships_the_five_skills_on_the_arms_that_reach_their_blocks(
    skills: dict[str, Skill],
) -> None:
    assert set(cs.SKILL_NAMES) <= set(shipped_library().names())
    for name, skill in skills.items():
        assert feature_arm(skill.features) == cs.SKILL_ARMS[name], name
        assert skill.initiate_states, name
        assert skill.goal_states, name
        assert len(skill.path()) == len(skill.states), f"{name} is one chain"
    refs = {n: [state_reference(s, s.state(k)) for k in s.path()] for n, s in skills.items()}
    assert refs == {
        "locate_blue": ["blue_block", "blue_block"],
        "push_blue": ["blue_block", "green_block", "green_block", "green_block"],
        "pickup_red": ["red_block", "red_block", "red_block", None],
        "place_red": ["green_block"] * 4,
        "rest": [None],
    }
    assert skills["rest"].features == arm_features("left_arm", fingers=False)
    (rest,) = skills["rest"].states.values()
    assert [rest.values[f] for f in skills["rest"].features] == pytest.approx(layout.REST_POSE)
    grips = [
        skills["pickup_red"].state(s).values["left_arm_finger_l"]
        for s in skills["pickup_red"].path()
    ]
    assert grips[:2] == pytest.approx([0.0115] * 2, abs=1e-4)
    assert max(grips[2:]) < 0.005, "closed on red, then lifted"


def test_the_teaching_script_makes_the_shipped_skills(skills: dict[str, Skill]) -> None:
    bench = Workbench(seed=0)
    taught = cs.train_construction_skills(bench)
    assert cs.construction_done(bench), "teaching builds the structure once"
    assert set(taught) == set(cs.SKILL_NAMES)
    for name, skill in taught.items():
        shipped = skills[name]
        assert skill.features == shipped.features
        assert len(skill.states) == len(shipped.states)
        for mine, theirs in zip(skill.path(), shipped.path(), strict=True):
            a, b = skill.state(mine), shipped.state(theirs)
            assert a.values.keys() == b.values.keys()
            assert [a.values[k] for k in a.values] == pytest.approx(
                [b.values[k] for k in a.values], abs=1e-4
            ), f"{name}: regenerate with python tools/teach_construction_skills.py"


def build(bench: Workbench, skills: dict[str, Skill]) -> None:
    runs = cs.play_construction(bench, skills)
    for name, executor in runs.items():
        assert executor.state is ExecutionState.DONE, f"{name}: {executor.reason}"
    assert list(runs) == list(cs.SKILL_NAMES)
    state = bench.state()
    assert predicates.bases_joined(state)
    assert predicates.red_on_top(state)
    assert bench.held() == {}


def test_playing_the_shipped_skills_in_order_builds_the_structure(
    skills: dict[str, Skill],
) -> None:
    bench = Workbench(seed=0)
    assert not predicates.bases_joined(bench.state())
    build(bench, skills)
    assert np.allclose(bench.arm("left_arm").joint_positions(), layout.REST_POSE, atol=0.01)


@pytest.mark.slow
@pytest.mark.parametrize("block", layout.BLOCK_NAMES)
@pytest.mark.parametrize("angle", [0, 90, 180, 270])
def test_the_skills_follow_a_block_moved_since_training(
    skills: dict[str, Skill], block: str, angle: int
) -> None:
    bench = Workbench(seed=0)
    start = bench.block_position(block)[:2]
    offset = MOVE * np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle))])
    bench.move_block(block, start + offset)
    build(bench, skills)


def test_the_task_trees_order_rests_each_arm_after_its_role(skills: dict[str, Skill]) -> None:
    """join_bases (locate, push, rest) on the right arm, then place_top (pick, place, rest)
    on the left: the joint-space ``rest`` retargeted to the right arm."""
    bench = Workbench(seed=0)
    for name, arm in (
        ("locate_blue", None),
        ("push_blue", None),
        ("rest", "right_arm"),
        ("pickup_red", None),
        ("place_red", None),
        ("rest", "left_arm"),
    ):
        executor = cs.play(bench, skills[name], arm)
        assert executor.state is ExecutionState.DONE, f"{name}: {executor.reason}"
    bench.step(0.5)
    assert predicates.construction_done(bench.state())
    for arm in layout.ARM_NAMES:
        assert np.allclose(bench.arm(arm).joint_positions(), layout.REST_POSE, atol=0.01)


def test_a_staged_pickup_shows_the_grasp_and_puts_red_back(skills: dict[str, Skill]) -> None:
    bench = Workbench(seed=0)
    red = bench.block_position("red_block")
    sequence = staged_demonstration(skills["pickup_red"], 3)  # above, down, closed, down, above
    assert len(sequence) == 5
    executor = cs.play(bench, skills["pickup_red"], keyframes=sequence)
    assert executor.state is ExecutionState.DONE, executor.reason
    assert executor.visited == sequence
    assert bench.held() == {}, "the reverse pass opened the gripper again"
    assert np.linalg.norm(bench.block_position("red_block") - red) < 0.01
    tcp = bench.arm("left_arm").end_effector_position()
    assert tcp[2] > red[2] + 0.07, "it ends above red, where it started"


def test_an_unreachable_block_fails_the_skill_with_the_reason(skills: dict[str, Skill]) -> None:
    bench = Workbench(seed=0)
    bench.move_block("red_block", (0.6, -0.3))  # far out of the left arm's reach
    executor = cs.play(bench, skills["pickup_red"])
    assert executor.state is ExecutionState.FAILED
    assert "no joint angles put the TCP at" in executor.reason
    assert "red_block" in executor.reason


def test_the_sim_adapters() -> None:
    bench = Workbench(seed=0)
    world = BenchWorld(bench)
    assert np.array_equal(world.object_position("blue_block"), bench.block_position("blue_block"))
    with pytest.raises(KeyError, match="blocks are"):
        world.object_position("yellow_block")
    with pytest.raises(KeyError, match="arms are"):
        world_solver(bench, "middle_arm")
    solve = world_solver(bench, "left_arm")
    red = bench.block_position("red_block")
    above = red + np.array([0.0, 0.0, 0.05])
    seed = reach.solve_world(bench, "left_arm", above, fingers_across=(0, 1, 0)).q
    point = red + np.array([0.03, -0.02, 0.05])  # the block moved: the seed's grasp, somewhere else
    q = solve(point, seed)
    assert q is not None
    reach.move(bench, "left_arm", q, 1.0)
    assert np.linalg.norm(bench.arm("left_arm").end_effector_position() - point) < 0.005
    fingers = tcp_pose(q)[:3, 1], tcp_pose(seed)[:3, 1]
    assert abs(float(fingers[0] @ fingers[1])) > 0.999, "the fingers close along the same line"
    assert solve(np.array([2.0, 2.0, 0.0]), seed) is None


def test_move_block_puts_a_block_at_rest_and_refuses_bad_places() -> None:
    bench = Workbench(seed=0)
    bench.move_block("blue_block", (0.2, -0.1))
    assert bench.block_position("blue_block") == pytest.approx([0.2, -0.1, layout.BASE_HALF[2]])
    before = bench.data.qpos.copy()
    for bad in ((math.nan, 0.0), (0.0,), (1.0, 0.0), (0.0, 0.5)):
        with pytest.raises(ValueError, match=r"block position|on the table"):
            bench.move_block("blue_block", bad)
    with pytest.raises(KeyError, match="blocks are"):
        bench.move_block("yellow_block", (0.0, 0.0))
    bench.grasp("hand", "green_block")
    with pytest.raises(ValueError, match="is held"):
        bench.move_block("green_block", (0.0, 0.0))
    assert np.array_equal(bench.data.qpos, before)
