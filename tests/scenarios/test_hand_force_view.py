"""The demo's live social force view: what a person sees while the scripted hand gestures."""

import io
import os
import subprocess
import sys

import numpy as np
import pytest

from cobench.apps.views.hand_force import HandForceViewOptions, frames, run
from cobench.scenarios.hand_paths import LANDMARKS, construction_gestures
from cobench.socialforce import SocialForceParams


def test_force_follows_the_gesture_from_blue_to_red() -> None:
    shown = frames(construction_gestures(), SocialForceParams(), np.random.default_rng(0))
    at_blue = [f for f in shown if f.label == "gesture at blue_block"]
    at_red = [f for f in shown if f.label == "gesture at red_block"]
    assert max(f.landmark_force["blue_block"] for f in at_blue) > 0.5
    assert max(f.landmark_force["red_block"] for f in at_blue) == 0.0
    assert max(f.landmark_force["red_block"] for f in at_red) > 0.5
    # While resting at the near edge nothing on the table feels any force.
    assert all(v == 0.0 for v in shown[5].landmark_force.values())


def test_run_is_deterministic_and_never_sleeps_at_speed_zero() -> None:
    slept: list[float] = []
    options = HandForceViewOptions(seed=5, speed=0.0, color=False, animate=False)
    first = io.StringIO()
    run(options, first, sleep=slept.append)
    second = io.StringIO()
    run(options, second, sleep=slept.append)
    assert first.getvalue() == second.getvalue()
    assert slept == []
    assert "\x1b[" not in first.getvalue()


def test_real_time_playback_sleeps_for_the_length_of_the_motion() -> None:
    slept: list[float] = []
    options = HandForceViewOptions(speed=2.0, color=False, animate=False)
    shown = run(options, io.StringIO(), sleep=slept.append)
    assert sum(slept) == pytest.approx(shown[-1].t / 2.0)


def test_cobench_demo_command_prints_the_view() -> None:
    env = {**os.environ, "PYTHONWARNINGS": "error"}
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "cobench",
            "demo",
            "--terminal",
            "--view",
            "hand",
            "--speed",
            "0",
            "--plain",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        check=True,
    )
    out = result.stdout
    assert out.count("cobench: social force of a scripted hand") >= 9
    assert "gesture at blue_block" in out
    assert all(f"{name[0].upper()} {name}" in out for name in LANDMARKS)
    assert result.stderr == ""
