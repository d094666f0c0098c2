"""The planner is core (docs/design.md §1): it loads no simulator, no network, no runtime."""

import subprocess
import sys

FORBIDDEN = ("mujoco", "mink", "zenoh", "cobench.sim", "cobench.runtime", "cobench.apps.web")


def test_planning_imports_without_the_simulator_or_the_network() -> None:
    probe = (
        "import sys, cobench.planning\n"
        f"loaded = [m for m in {FORBIDDEN!r} if m in sys.modules]\n"
        "print(','.join(loaded))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True
    )
    assert result.stdout.strip() == "", f"cobench.planning loads {result.stdout.strip()}"
