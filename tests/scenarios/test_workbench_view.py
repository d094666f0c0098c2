"""``cobench demo``: the simulated workbench builds the structure, shown frame by frame."""

import io
import os
import subprocess
import sys

from cobench.apps.views.workbench import WorkbenchViewOptions, run


def test_the_demo_builds_the_structure_and_shows_the_force_of_the_hand() -> None:
    out = io.StringIO()
    slept: list[float] = []
    result = run(
        WorkbenchViewOptions(speed=2.0, fps=2.0, color=False, animate=False),
        out,
        sleep=slept.append,
    )
    text = out.getvalue()
    assert result == {"bases_joined": True, "red_on_top": True}
    assert "gesture at blue" in text
    assert "grasp red" in text
    felt = [
        float(line.split("blue_block ")[1].split()[0])
        for line in text.splitlines()
        if line.startswith("force at")
    ]
    assert max(felt) > 0.3, "the hand's gesture and push put force on the blue block"
    assert sum(slept) > 5.0, "real-time playback (at 2x) sleeps for the motion's duration"


def test_cobench_demo_exits_zero_once_built() -> None:
    env = {**os.environ, "PYTHONWARNINGS": "error"}
    result = subprocess.run(
        [sys.executable, "-m", "cobench", "demo", "--terminal", "--speed", "0", "--plain"],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.rstrip().endswith("bases joined True, red on top True")
    assert result.stderr == ""
