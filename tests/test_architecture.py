"""The layer rule (docs/architecture.md), as the import-linter contracts in pyproject.toml
check it: the checker passes on the tree and fails on an upward import, even one inside a
function, and on the core importing the simulator."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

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
    assert "Contracts: 3 kept, 0 broken." in result.stdout, result.stdout


SNEAKY = "\n\ndef _sneaky() -> object:\n    from cobench.apps.cli import main\n\n    return main\n"


@pytest.mark.parametrize(
    ("module", "added", "chain"),
    [
        # inside a function: only a checker that reads every import statement sees it
        ("socialforce/field.py", SNEAKY, "cobench.socialforce.field -> cobench.apps.cli"),
        (
            "runtime/clock.py",
            "\n\nimport cobench.scenarios.config  # noqa: E402\n",
            "cobench.runtime.clock -> cobench.scenarios.config",
        ),
        # the core loading the simulator breaks the forbidden contract
        (
            "planning/planner.py",
            "\n\nimport mujoco  # noqa: E402\n",
            "cobench.planning.planner -> mujoco",
        ),
    ],
)
def test_an_import_against_the_layers_breaks_the_contract(
    tmp_path: Path, module: str, added: str, chain: str
) -> None:
    root = _copy(tmp_path)
    path = root / "src" / "cobench" / module
    path.write_text(path.read_text() + added)
    result = _lint_imports(root)
    assert result.returncode != 0, result.stdout
    assert chain in result.stdout, result.stdout
