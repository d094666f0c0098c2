"""The layer rule (docs/architecture.md), as the import-linter contracts in pyproject.toml
check it: the checker passes on the tree and fails on an upward import, even one inside a
function, and on the core importing the simulator."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def _lint_imports(root: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(root / "src"))
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache", "--config", str(root / "pyproject.toml")],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def _copy(tmp_path: Path) -> Path:
    shutil.copytree(ROOT / "src", tmp_path / "src", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def test_the_tree_keeps_its_layers() -> None:
    result = _lint_imports(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Contracts: 2 kept, 0 broken." in result.stdout, result.stdout


def test_an_upward_import_inside_a_function_breaks_the_contract(tmp_path: Path) -> None:
    root = _copy(tmp_path)
    field = root / "src" / "cobench" / "socialforce" / "field.py"
    field.write_text(
        field.read_text()
        + "\n\ndef _sneaky() -> object:\n    from cobench.apps.cli import main\n\n    return main\n"
    )
    result = _lint_imports(root)
    assert result.returncode != 0, result.stdout
    assert "cobench.socialforce.field -> cobench.apps.cli" in result.stdout, result.stdout


def test_the_runtime_importing_a_scenario_breaks_the_contract(tmp_path: Path) -> None:
    root = _copy(tmp_path)
    clock = root / "src" / "cobench" / "runtime" / "clock.py"
    clock.write_text(clock.read_text() + "\n\nimport cobench.scenarios.config  # noqa: E402\n")
    result = _lint_imports(root)
    assert result.returncode != 0, result.stdout
    assert "cobench.runtime.clock -> cobench.scenarios.config" in result.stdout, result.stdout


def test_the_core_importing_the_simulator_breaks_the_contract(tmp_path: Path) -> None:
    root = _copy(tmp_path)
    planner = root / "src" / "cobench" / "planning" / "planner.py"
    planner.write_text(planner.read_text() + "\n\nimport mujoco  # noqa: E402\n")
    result = _lint_imports(root)
    assert result.returncode != 0, result.stdout
    assert "cobench.planning.planner -> mujoco" in result.stdout, result.stdout
