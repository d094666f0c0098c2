"""A whole fig5 episode with the robot's arms driven over ROS (``cobench run --arms ros``),
and ``cobench node sim-arm --ros`` as its own process, driven by ``RosArmController``."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from cobench.hardware import shipped_profile
from cobench.hardware.ros_arm import RosArmController
from cobench.robot.conformance import ConformanceLimits, check_controller
from cobench.scenarios.config import ScenarioConfig
from cobench.scenarios.episode import run_scenario
from cobench.scenarios.ros_arms import RosArmsRobot, ros_arms_robot
from cobench.scene import layout


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 3])
def test_a_fig5_episode_completes_with_the_arms_driven_over_ros(seed: int) -> None:
    robots: list[RosArmsRobot] = []
    build = ros_arms_robot()

    def keep(episode):  # type: ignore[no-untyped-def]
        robot = build(episode)
        assert isinstance(robot, RosArmsRobot)
        robots.append(robot)
        return robot

    config = ScenarioConfig("fig5", seed=seed)
    over_ros = run_scenario(config, robot=keep)
    assert over_ros.completed, over_ros.to_dict()["events"][-5:]
    bridge = robots[0].bridge
    assert bridge.refused == []
    sent = sum(c.sent for c in robots[0].controllers.values())
    assert sent == bridge.received > 10  # every command crossed the WebSocket
    # the same team, the same task: the robot ran the skills it runs on the arms directly
    direct = run_scenario(config)
    assert {e["node"] for e in direct.events if e["type"] == "skill_done"} == {
        e["node"] for e in over_ros.events if e["type"] == "skill_done"
    }


def test_cobench_run_refuses_arms_over_ros_with_distributed() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "cobench", "run", "fig5", "--arms", "ros", "--distributed"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2
    assert "--arms ros drives an embedded run's arms" in done.stderr
    bad = subprocess.run(
        [sys.executable, "-m", "cobench", "run", "fig5", "--arms", "ros", "--arm-profile", "ur5"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert bad.returncode == 2
    assert "cannot read it" in bad.stderr


# Over a network the joints are sampled at wall-clock instants while the arm moves on its own
# clock: a sample a tick late reads as a burst of speed, so the speed check gets more room.
NETWORK_LIMITS = ConformanceLimits(dt=0.05, speed_factor=1.5)


@pytest.mark.slow
def test_a_ros_arm_controller_passes_the_conformance_check_on_the_sim_arm_node() -> None:
    process = subprocess.Popen(
        [sys.executable, "-m", "cobench", "node", "sim-arm", "--ros", "--port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    try:
        assert process.stdout is not None
        line = process.stdout.readline()
        found = re.search(r"at (ws://127\.0\.0\.1:\d+)", line)
        assert found, line + (process.stderr.read() if process.poll() is not None else "")
        base = layout.arm_base_pose("right_arm")
        profile = shipped_profile("youbot-sim")
        with RosArmController(found[1], "/right_arm", profile, base=base) as arm:
            passed = check_controller(arm, time.sleep, base=base, limits=NETWORK_LIMITS)
            assert "stop() halts the arm" in passed
            assert "end_effector_position matches forward kinematics" in passed
            assert arm.bad_states == 0
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=20) == 0
    finally:
        if process.poll() is None:
            process.kill()
        process.communicate(timeout=20)  # and close its pipes


def test_the_sim_arm_node_refuses_a_bad_profile_in_one_line(tmp_path) -> None:  # type: ignore[no-untyped-def]
    profile = tmp_path / "arm.yaml"
    profile.write_text(json.dumps({"name": "x", "joints": []}))
    done = subprocess.run(
        [sys.executable, "-m", "cobench", "node", "sim-arm", "--ros", "--port", "0",
         "--profile", str(profile)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0
    assert str(profile) in done.stderr
    assert "'joints' must list 5 joints" in done.stderr
