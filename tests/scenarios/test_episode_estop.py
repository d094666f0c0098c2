"""The emergency stop in an embedded episode on the simulated workbench: engaged while the robot
runs a skill, every arm is held from the next physics step, stays where it stopped even when
commanded, is not released without a person's name, and once released the episode goes on
and completes; an episode whose stop never engages has no trace of it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cobench.robot.estop import EStopLatch
from cobench.scenarios.config import ScenarioConfig
from cobench.scenarios.episode import Episode, run_scenario
from cobench.scene import layout

ENGAGE_AT = 3.0
"""fig5, seed 0: the right arm is half way through locate_blue."""
RELEASE_AT = 5.0


def test_a_stop_halts_every_arm_at_the_next_step_holds_and_the_episode_completes(
    tmp_path: Path,
) -> None:
    config = ScenarioConfig("fig5", seed=0)
    latch = EStopLatch()
    episode = Episode(config, tmp_path / "tree.taskdb", estop=latch)
    arms = {name: episode.bench.arm(name) for name in layout.ARM_NAMES}
    try:
        while episode.bench.time < ENGAGE_AT:
            assert episode.step()
        assert arms["right_arm"].is_commanded()  # moving when the stop comes
        latch.engage(episode.bench.time, "button")
        engaged_at = round(episode.bench.time, 4)  # the next physics step starts here
        assert episode.step()
        assert not any(arm.is_commanded() for arm in arms.values())  # held within the tick
        while episode.bench.time < ENGAGE_AT + 0.5:  # the arm comes to rest at its hold
            episode.step()
        settled = {name: arm.joint_positions() for name, arm in arms.items()}
        elsewhere = np.asarray(layout.REST_POSE) + np.array([0.3, 0.4, -0.3, 0.4, 0.2])
        arms["left_arm"].command_joints(elsewhere, 0.5)  # told to move while stopped
        arms["left_arm"].command_gripper(0.0)
        with pytest.raises(ValueError, match="person"):
            latch.release(episode.bench.time, "")
        while episode.bench.time < RELEASE_AT:
            assert episode.step()
            assert not any(arm.is_commanded() for arm in arms.values())
        for name, arm in arms.items():
            np.testing.assert_allclose(arm.joint_positions(), settled[name], atol=2e-3)
        latch.release(episode.bench.time, "alice")
        released_at = round(episode.bench.time, 4)
        result = episode.run()
    finally:
        episode.close()
    assert result.completed
    ours = [e for e in result.events if e["agent"] == "estop"]
    assert [(e["type"], e["t"]) for e in ours] == [
        ("stopped", engaged_at),
        ("released", released_at),
    ]
    assert ours[0]["source"] == "button"
    assert ours[0]["arms"] == list(layout.ARM_NAMES)
    assert "failed" not in ours[0]
    assert ours[1]["by"] == "alice"
    robot = [(e["type"], e["node"]) for e in result.events if e["type"].startswith("emergency")]
    assert robot == [("emergency_stop", "locate_blue"), ("emergency_release", "locate_blue")]
    done = next(e for e in result.events if e["type"] == "skill_done")
    assert done["node"] == "locate_blue"
    assert done["t"] > released_at


def test_an_episode_whose_stop_never_engages_is_the_episode_without_one(tmp_path: Path) -> None:
    config = ScenarioConfig("fig5", seed=1)
    episode = Episode(config, tmp_path / "tree.taskdb", estop=EStopLatch())
    try:
        watched = episode.run()
    finally:
        episode.close()
    assert json.dumps(watched.to_dict()) == json.dumps(run_scenario(config).to_dict())
    assert not any(e["agent"] == "estop" or "emergency" in e["type"] for e in watched.events)
