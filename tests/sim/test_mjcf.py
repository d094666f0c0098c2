"""The MuJoCo arm: poses agree with the numpy kinematics; names, limits, dynamics, grasp."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cobench.robot import YOUBOT_ARM, link_poses, tcp_position
from cobench.robot.kinematics import rpy_matrix
from cobench.sim.mjcf import (
    ArmDynamics,
    add_arm,
    arm_model,
    set_recommended_options,
    tracking_ctrl,
)

MODEL = arm_model()
LOWER, UPPER = np.array(YOUBOT_ARM.lower), np.array(YOUBOT_ARM.upper)
ARM_JOINTS = tuple(f"arm_joint_{k}" for k in range(1, 6))


def configurations() -> st.SearchStrategy[np.ndarray]:
    return st.tuples(*(st.floats(j.lower, j.upper) for j in YOUBOT_ARM.joints)).map(np.array)


def qpos_of(model: Any, prefix: str, q: np.ndarray) -> np.ndarray:
    qpos = model.qpos0.copy()
    for k in range(5):
        qpos[model.joint(f"{prefix}_joint_{k + 1}").qposadr[0]] = q[k]
    return qpos


def quat_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def assert_poses_match(model: Any, data: Any, prefix: str, q: np.ndarray, base: np.ndarray) -> None:
    for k, pose in enumerate(link_poses(q, base=base)):
        body = model.body(f"{prefix}_link_{k}").id
        assert np.max(np.abs(data.xpos[body] - pose[:3, 3])) <= 1e-6
        assert np.max(np.abs(data.xmat[body].reshape(3, 3) - pose[:3, :3])) <= 1e-6
    site = model.site(f"{prefix}_tcp").id
    assert np.max(np.abs(data.site_xpos[site] - tcp_position(q, base=base))) <= 1e-6


@settings(max_examples=200, deadline=None)
@given(configurations())
def test_mujoco_link_poses_match_kinematics(q: np.ndarray) -> None:
    data = mujoco.MjData(MODEL)
    data.qpos[:] = qpos_of(MODEL, "arm", q)
    mujoco.mj_kinematics(MODEL, data)
    assert_poses_match(MODEL, data, "arm", q, np.eye(4))


def two_arm_spec() -> tuple[Any, list[np.ndarray]]:
    """Two arms on a table, one turned and tilted, in a spec that keeps MJCF's degrees."""
    spec = mujoco.MjSpec()
    assert spec.compiler.degree  # MJCF's default: add_arm must still give radian ranges.
    stand = spec.worldbody.add_body(name="stand", pos=[0.1, -0.2, 0.3], quat=[1, 0, 0, 0])
    half = math.radians(30) / 2
    quat = (math.cos(half), 0.0, math.sin(half) * 0.6, math.sin(half) * 0.8)
    add_arm(spec, spec.worldbody, "left_arm", (-0.25, 0.3, 0.0), (0, 0, 0, 1))
    add_arm(spec, stand, "right_arm", (0.25, 0.3, 0.0), quat)
    left, right = np.eye(4), np.eye(4)
    left[:3, :3], left[:3, 3] = quat_matrix(0, 0, 0, 1), (-0.25, 0.3, 0.0)
    right[:3, :3], right[:3, 3] = quat_matrix(*quat), (0.35, 0.1, 0.3)
    return spec, [left, right]


TWO_SPEC, TWO_BASES = two_arm_spec()
TWO = TWO_SPEC.compile()


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(configurations(), configurations())
def test_two_placed_arms_match_kinematics(q_left: np.ndarray, q_right: np.ndarray) -> None:
    data = mujoco.MjData(TWO)
    data.qpos[:] = qpos_of(TWO, "left_arm", q_left)
    right = qpos_of(TWO, "right_arm", q_right)
    for k in range(5):
        adr = TWO.joint(f"right_arm_joint_{k + 1}").qposadr[0]
        data.qpos[adr] = right[adr]
    mujoco.mj_kinematics(TWO, data)
    assert_poses_match(TWO, data, "left_arm", q_left, TWO_BASES[0])
    assert_poses_match(TWO, data, "right_arm", q_right, TWO_BASES[1])


def test_mujoco_euler_is_urdf_rpy() -> None:
    rpy = np.array([0.3, -0.7, 2.1])
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, rpy, "XYZ")
    assert np.allclose(quat_matrix(*quat), rpy_matrix(rpy), atol=1e-12)


@pytest.mark.parametrize("model", [MODEL, TWO], ids=["arm_model", "two_arms"])
def test_names_limits_and_actuators(model: Any) -> None:
    prefixes = ["arm"] if model is MODEL else ["left_arm", "right_arm"]
    for prefix in prefixes:
        for k in range(6):
            assert model.body(f"{prefix}_link_{k}").mass[0] == pytest.approx(
                YOUBOT_ARM.link_masses[k]
            )
        for k, joint in enumerate(YOUBOT_ARM.joints):
            name = f"{prefix}_joint_{k + 1}"
            jnt, act = model.joint(name), model.actuator(name)
            assert jnt.type[0] == mujoco.mjtJoint.mjJNT_HINGE
            assert bool(jnt.limited[0])
            assert jnt.range == pytest.approx([joint.lower, joint.upper])
            assert act.ctrlrange == pytest.approx([joint.lower, joint.upper])
            assert act.forcerange == pytest.approx([-joint.effort, joint.effort])
            assert model.jnt_actfrcrange[jnt.id] == pytest.approx([-joint.effort, joint.effort])
        for side in ("l", "r"):
            name = f"{prefix}_finger_{side}"
            assert model.body(name).id > 0
            jnt, act = model.joint(name), model.actuator(name)
            assert jnt.type[0] == mujoco.mjtJoint.mjJNT_SLIDE
            assert jnt.range == pytest.approx([0.0, YOUBOT_ARM.finger_max])
            assert act.ctrlrange == pytest.approx([0.0, YOUBOT_ARM.finger_max])
        assert model.site(f"{prefix}_tcp").id >= 0


def test_fingers_open_symmetrically_along_y() -> None:
    data = mujoco.MjData(MODEL)
    q = np.array(YOUBOT_ARM.candle)
    gaps = []
    for opening in (0.0, YOUBOT_ARM.finger_max):
        data.qpos[:] = qpos_of(MODEL, "arm", q)
        data.qpos[MODEL.joint("arm_finger_l").qposadr[0]] = opening
        data.qpos[MODEL.joint("arm_finger_r").qposadr[0]] = opening
        mujoco.mj_kinematics(MODEL, data)
        link5 = link_poses(q)[5]
        inv = np.linalg.inv(link5)
        centres = [
            (inv @ np.r_[data.geom_xpos[MODEL.geom(f"arm_finger_{s}_pad").id], 1])[:3]
            for s in ("l", "r")
        ]
        assert centres[0] == pytest.approx(centres[1] * [1, -1, 1], abs=1e-9)
        gaps.append(2 * centres[0][1] - YOUBOT_ARM.finger_size[1])
    # Inner faces: 35 mm apart closed, 58 mm open.
    assert gaps == pytest.approx([0.035, 0.058], abs=1e-9)


def test_bad_arguments() -> None:
    spec = mujoco.MjSpec()
    with pytest.raises(ValueError, match="prefix"):
        add_arm(spec, spec.worldbody, "1arm")
    with pytest.raises(ValueError, match="unit quaternion"):
        add_arm(spec, spec.worldbody, "arm", base_quat=(1, 1, 0, 0))
    with pytest.raises(ValueError, match="kp"):
        add_arm(spec, spec.worldbody, "arm", dynamics=ArmDynamics(kp=(1.0,)))


def min_jerk(q0: np.ndarray, q1: np.ndarray, duration: float, t: float) -> tuple[Any, Any]:
    s = min(1.0, t / duration)
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    rate = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration if s < 1 else 0.0
    return q0 + (q1 - q0) * blend, (q1 - q0) * rate


@pytest.mark.parametrize("feedforward", [False, True])
def test_position_control_tracks_a_smooth_trajectory(feedforward: bool) -> None:
    data = mujoco.MjData(MODEL)
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(4):
        q0, q1 = rng.uniform(LOWER + 0.3, UPPER - 0.3, size=(2, 5))
        # Peak speed of a minimum-jerk move is 1.875 times its mean: at the speed limit.
        duration = max(0.5, float(np.max(np.abs(q1 - q0))) / (math.pi / 2) * 1.875)
        mujoco.mj_resetData(MODEL, data)
        data.qpos[:] = qpos_of(MODEL, "arm", q0)
        steps = round(duration / MODEL.opt.timestep)
        for i in range(steps + 250):
            ref, rate = min_jerk(q0, q1, duration, i * MODEL.opt.timestep)
            if feedforward:
                data.ctrl[:5] = tracking_ctrl(MODEL, ARM_JOINTS, ref, rate)
            else:
                data.ctrl[:5] = ref
            mujoco.mj_step(MODEL, data)
            worst = max(worst, float(np.max(np.abs(data.qpos[:5] - ref))))
        assert data.qpos[:5] == pytest.approx(q1, abs=1e-3)  # 0.5 s after the end
    assert worst < (0.005 if feedforward else 0.1)


def test_holds_pose_against_gravity() -> None:
    data = mujoco.MjData(MODEL)
    q = np.array(YOUBOT_ARM.candle)
    q[1] += 1.4  # shoulder tilted forward: the arm nearly horizontal
    data.qpos[:] = qpos_of(MODEL, "arm", q)
    data.ctrl[:5] = q
    for _ in range(1000):
        mujoco.mj_step(MODEL, data)
    assert data.qpos[:5] == pytest.approx(q, abs=1e-4)
    shoulder = MODEL.joint("arm_joint_2").dofadr[0]
    assert abs(data.qfrc_actuator[shoulder]) <= YOUBOT_ARM.joints[1].effort + 1e-9


def test_grasps_and_lifts_a_5cm_block() -> None:
    spec = mujoco.MjSpec()
    set_recommended_options(spec)
    handles = add_arm(spec, spec.worldbody, "arm")
    # The gripper pointing down (approach -z) over the block; the block centred on the TCP.
    q = np.array([2.9496, 2.2, -1.6, 2.55, 2.9234])
    tcp = link_poses(q)[5] @ np.r_[YOUBOT_ARM.tcp_offset, 1]
    rotation = link_poses(q)[5][:3, :3]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.flatten())
    block = spec.worldbody.add_body(name="block", pos=tcp[:3], quat=quat)
    block.add_freejoint()
    block.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.025] * 3, density=700, condim=4)
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_of(model, "arm", q)
    fingers = [model.joint(n).qposadr[0] for n in handles.finger_joints]
    finger_act = [model.actuator(n).id for n in handles.finger_actuators]
    data.qpos[fingers] = YOUBOT_ARM.finger_max
    data.ctrl[:5] = q
    data.ctrl[finger_act] = 0.0  # close on the block
    for _ in range(250):
        mujoco.mj_step(model, data)
    assert data.qpos[fingers] == pytest.approx([0.0075, 0.0075], abs=1e-3)
    lifted = q.copy()
    lifted[1] -= 0.4  # raise the arm
    for i in range(1000):  # lift for 1 s, hold for 1 s
        ref, _ = min_jerk(q, lifted, 1.0, i * model.opt.timestep)
        data.ctrl[:5] = ref
        mujoco.mj_step(model, data)
    site = data.site_xpos[model.site(handles.tcp_site).id]
    centre = data.xpos[model.body("block").id]
    assert site[2] > tcp[2] + 0.05
    assert np.linalg.norm(centre - site) < 0.004  # held, creeping well under 2 mm/s
