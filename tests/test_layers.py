"""The architecture's rule (DESIGN.md §1): the core never loads the simulator or the network."""

import subprocess
import sys

import pytest

FORBIDDEN = ("mujoco", "mink", "zenoh", "cobench.sim", "cobench.runtime", "cobench.web")


@pytest.mark.parametrize(
    "package", ["cobench.socialforce", "cobench.tasks", "cobench.skills", "cobench.planning"]
)
def test_a_core_package_imports_without_the_simulator_or_the_network(package: str) -> None:
    probe = (
        f"import sys, {package}\n"
        f"loaded = [m for m in {FORBIDDEN!r} if m in sys.modules]\n"
        "print(','.join(loaded))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True
    )
    assert result.stdout.strip() == "", f"{package} loads {result.stdout.strip()}"
