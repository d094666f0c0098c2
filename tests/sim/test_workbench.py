"""The simulated workbench: model, arms, hand, camera, determinism, and the construction task
done by a scripted human and a scripted arm."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cobench.robot.conformance import check_controller
from cobench.robot.kinematics import tcp_position
from cobench.robot.youbot import YOUBOT_ARM
from cobench.scenarios.scripted_build import build, raised
from cobench.scene import layout, predicates
from cobench.sim import reach
from cobench.sim.human import HumanScript, SimulatedHuman
from cobench.sim.workbench import Workbench

PUSH_BLUE = {
    "actions": [
        {"action": "push", "block": "blue_block", "to": list(layout.JOIN_SITE), "duration": 4.0},
        {"action": "reach", "target": list(layout.HAND_START), "duration": 1.0},
    ]
}


@pytest.fixture(scope="module")
def still() -> Workbench:
    """A workbench nobody moves (for read-only checks)."""
    return Workbench(seed=0)


def play(bench: Workbench, script: dict, seed: int = 1, limit: float = 30.0) -> SimulatedHuman:
    human = SimulatedHuman(bench, HumanScript.from_dict(script), np.random.default_rng(seed))
    while not human.finished and bench.time < limit:
        bench.step(0.01)
        human.update()
    assert human.finished, "the script did not finish in time"
    return human


def test_model_names_are_those_of_the_design(still: Workbench) -> None:
    mujoco = still.mujoco
    model = still.model

    def has(kind: object, name: str) -> bool:
        return mujoco.mj_name2id(model, kind, name) >= 0

    for arm in layout.ARM_NAMES:
        for k in range(6):
            assert has(mujoco.mjtObj.mjOBJ_BODY, f"{arm}_link_{k}")
        for k in range(1, 6):
            assert has(mujoco.mjtObj.mjOBJ_JOINT, f"{arm}_joint_{k}")
        for side in ("l", "r"):
            assert has(mujoco.mjtObj.mjOBJ_BODY, f"{arm}_finger_{side}")
    for name in ("red_block", "green_block", "blue_block", "hand"):
        assert has(mujoco.mjtObj.mjOBJ_BODY, name)
    assert has(mujoco.mjtObj.mjOBJ_CAMERA, "kinect")
    bases = [reach.base_pose(a)[:3, 3] for a in layout.ARM_NAMES]
    assert np.linalg.norm(bases[0] - bases[1]) == pytest.approx(0.5)
    assert all(b[1] > 0 for b in bases), "the arms stand on the far side, facing the human"


def test_the_sim_arm_tcp_agrees_with_forward_kinematics(still: Workbench) -> None:
    for arm in layout.ARM_NAMES:
        controller = still.arm(arm)
        pose = reach.base_pose(arm)
        expected = pose[:3, :3] @ tcp_position(controller.joint_positions()) + pose[:3, 3]
        assert np.linalg.norm(controller.end_effector_position() - expected) < 1e-6


@pytest.mark.parametrize("arm", layout.ARM_NAMES)
def test_each_sim_arm_passes_the_controller_conformance_check(arm: str) -> None:
    bench = Workbench(seed=0)
    passed = check_controller(bench.arm(arm), bench.step, base=reach.base_pose(arm))
    assert "end_effector_position matches forward kinematics" in passed


def test_an_arm_follows_its_commanded_trajectory() -> None:
    bench = Workbench(seed=0)
    arm = bench.arm("right_arm")
    target = np.array([2.9496, 1.2, -1.8, 1.8, 2.92])
    arm.command_joints(target, 2.0)
    worst = 0.0
    while arm.is_moving() and bench.time < 10:
        bench.step(0.01)
        worst = max(worst, float(np.max(np.abs(arm.joint_positions() - arm.setpoint(bench.time)))))
    assert worst < 0.02, f"tracking error {worst:.4f} rad"
    assert np.max(np.abs(arm.joint_positions() - target)) < 2e-3
    assert bench.time >= 2.0
    other = bench.arm("left_arm").joint_positions()
    assert np.max(np.abs(other - np.array(layout.REST_POSE))) < 2e-3, "the other arm held still"


def test_every_block_and_the_join_site_is_within_reach_and_the_middle_of_both() -> None:
    bench = Workbench(seed=0)
    places = {name: bench.block_position(name) for name in layout.BLOCK_NAMES}
    places["join_site"] = np.array([*layout.JOIN_SITE, 2 * layout.BASE_HALF[2] + 0.02])
    for name, point in places.items():
        reachable = [
            arm
            for arm in layout.ARM_NAMES
            if reach.solve_world(bench, arm, raised(point, 0.03)).converged
        ]
        assert reachable, f"no arm reaches {name}"
    middle = np.array([0.0, 0.05, 0.06])
    for arm in layout.ARM_NAMES:
        assert reach.solve_world(bench, arm, middle).converged, f"{arm} misses the middle"


def test_the_hand_pushes_blue_against_green() -> None:
    bench = Workbench(seed=0)
    assert not predicates.bases_joined(bench.state())
    play(bench, PUSH_BLUE)
    assert predicates.bases_joined(bench.state())
    assert np.linalg.norm(bench.block_position("red_block")[:2] - (-0.38, 0.04)) < 1e-3


def test_the_hand_picks_and_carries_a_block() -> None:
    bench = Workbench(seed=0)
    script = {
        "timing_noise": 0.0,
        "actions": [
            {"action": "pick", "block": "green_block", "duration": 2.0},
            {"action": "place", "to": [0.0, -0.15], "duration": 3.0},
            {"action": "reach", "target": list(layout.HAND_START), "duration": 1.0},
        ],
    }
    play(bench, script)
    green = bench.block_position("green_block")
    assert np.linalg.norm(green[:2] - (0.0, -0.15)) < 0.01
    assert green[2] == pytest.approx(layout.BASE_HALF[2], abs=0.005)
    assert bench.held() == {}


def test_human_and_arm_build_the_structure_together() -> None:
    bench = Workbench(seed=0)
    for _ in build(bench):
        pass
    bench.step(0.5)
    state = bench.state()
    assert predicates.bases_joined(state)
    assert predicates.red_on_top(state)
    assert predicates.construction_done(state)


def test_an_empty_closed_gripper_holds_nothing_and_an_opened_one_lets_go() -> None:
    bench = Workbench(seed=0)
    reach.grip(bench, "right_arm", 0.0)
    assert bench.held() == {}
    bench.grasp("hand", "blue_block")
    with pytest.raises(ValueError, match="already holds"):
        bench.grasp("hand", "red_block")
    with pytest.raises(ValueError, match="already held"):
        bench.grasp("left_arm", "blue_block")
    bench.release("hand")
    assert bench.held() == {}


def test_camera_points_lie_on_the_blocks_surfaces(still: Workbench) -> None:
    cloud = still.camera().capture()
    assert cloud.xyz.dtype == np.float32
    assert cloud.rgb.dtype == np.uint8
    assert cloud.xyz.shape == cloud.rgb.shape
    assert cloud.t == still.time
    for spec in layout.BLOCKS:
        centre = still.block_position(spec.name)
        hx, hy, hz = spec.half_size
        inside = (np.abs(cloud.xyz[:, 0] - centre[0]) < hx - 0.005) & (
            np.abs(cloud.xyz[:, 1] - centre[1]) < hy - 0.005
        )
        on = cloud.xyz[inside]
        assert len(on) > 30, f"too few points on {spec.name}"
        top = centre[2] + hz
        assert np.max(np.abs(on[:, 2] - top)) < 0.02, f"points off the top of {spec.name}"
        colour = cloud.rgb[inside].mean(axis=0)
        assert int(np.argmax(colour)) == int(np.argmax(spec.rgba[:3])), spec.name
    table = cloud.xyz[
        (np.abs(cloud.xyz[:, 0]) < 0.8) & (cloud.xyz[:, 1] < -0.2) & (cloud.xyz[:, 1] > -0.3)
    ]
    table = table[np.abs(table[:, 0] - layout.HAND_START[0]) > 0.1]  # not under the forearm
    assert np.median(np.abs(table[:, 2])) < 0.005


def test_camera_noise_is_kinect_like_and_seeded() -> None:
    exact = Workbench(seed=0, camera_noise=0.0).camera().capture()
    noisy = Workbench(seed=0).camera().capture()
    again = Workbench(seed=0).camera().capture()
    other = Workbench(seed=1).camera().capture()
    assert np.array_equal(noisy.xyz, again.xyz)
    assert not np.array_equal(noisy.xyz, other.xyz)
    assert len(exact) == len(noisy)
    # The camera looks straight down, so depth error is height error; it grows with depth.
    depth = layout.KINECT_POSITION[2] - exact.xyz[:, 2].astype(float)
    normalised = (noisy.xyz[:, 2] - exact.xyz[:, 2]) / layout.kinect_depth_sigma(depth)
    assert float(np.std(normalised)) == pytest.approx(1.0, abs=0.05)
    assert float(np.max(np.abs(normalised))) < 6.0


def episode(seed: int) -> tuple[np.ndarray, np.ndarray]:
    bench = Workbench(seed=seed)
    human = SimulatedHuman(bench, HumanScript.from_dict(PUSH_BLUE), np.random.default_rng(seed))
    bench.arm("right_arm").command_joints([2.5, 1.0, -1.5, 2.0, 2.9], 1.5)
    trace = []
    for _ in range(150):
        bench.step(0.02)
        human.update()
        trace.append(bench.data.qpos.copy())
    return np.array(trace), bench.camera().capture().xyz


def test_the_same_seed_gives_a_bit_identical_episode() -> None:
    trace_a, cloud_a = episode(3)
    trace_b, cloud_b = episode(3)
    trace_c, _ = episode(4)
    assert np.array_equal(trace_a, trace_b)
    assert np.array_equal(cloud_a, cloud_b)
    assert not np.array_equal(trace_a, trace_c), "the human's noise follows the seed"


def test_bad_hand_positions_are_refused_and_change_nothing(still: Workbench) -> None:
    before = still.hand_position()
    for bad in ([math.nan, 0, 0.1], [0, 0], [5.0, 0, 0.1], [0, 0, -0.2]):
        with pytest.raises(ValueError, match="hand position"):
            still.set_hand(bad)
        assert np.array_equal(still.hand_position(), before)


def test_bad_steps_and_names_are_refused(still: Workbench) -> None:
    with pytest.raises(ValueError, match="dt"):
        still.step(0.0)
    with pytest.raises(KeyError, match="arms are"):
        still.arm("middle_arm")
    with pytest.raises(KeyError, match="blocks are"):
        still.block_position("yellow_block")


def test_reset_restores_the_start() -> None:
    bench = Workbench(seed=0)
    start = bench.data.qpos.copy()
    play(bench, PUSH_BLUE)
    bench.arm("left_arm").command_joints([2.5, 1.0, -1.5, 2.0, 2.9], 1.0)
    bench.step(1.0)
    bench.reset(0)
    assert bench.time == 0.0
    assert np.array_equal(bench.data.qpos, start)
    assert not bench.arm("left_arm").is_moving()


def test_a_gripper_closing_on_a_block_the_hand_holds_does_not_break_the_step() -> None:
    bench = Workbench(seed=0)
    bench.grasp("hand", "red_block")
    for _ in robot_part_steps(bench):
        pass
    assert bench.held() == {"hand": "red_block"}


def robot_part_steps(bench: Workbench):  # the arm reaches for red, which the hand holds
    from cobench.scenarios.scripted_build import robot_part

    for k, label in enumerate(robot_part(bench)):
        if label == "lift red" or k > 2000:
            return
        yield label


def test_the_sim_gripper_moves_at_the_real_speed_reports_motion_and_stops() -> None:
    bench = Workbench(seed=0)
    arm = bench.arm("left_arm")
    arm.command_gripper(0.0)
    bench.step(0.1)
    assert arm.is_moving(), "the fingers are still travelling"
    stroke = YOUBOT_ARM.finger_max / YOUBOT_ARM.finger_velocity
    assert arm.gripper() > YOUBOT_ARM.finger_max * (1 - 0.1 / stroke) - 1e-3
    arm.stop()
    held = arm.gripper()
    bench.step(0.5)
    assert arm.gripper() == pytest.approx(held, abs=3e-4)
    arm.command_gripper(0.0)
    bench.step(stroke + 0.3)
    assert not arm.is_moving()
    assert arm.gripper() < 1e-3


def test_a_script_target_out_of_the_hands_reach_is_refused_when_read() -> None:
    from cobench.sim.human import ScriptError

    bad = {"actions": [{"action": "reach", "target": [0, -0.2, -0.05], "duration": 1.0}]}
    with pytest.raises(ScriptError, match="out of the hand's reach"):
        HumanScript.from_dict(bad)
