"""The authors' 26 lab skill files, shipped with the tests (tests/data/shl-skills, SOURCE.md
there says where they come from), for the tests that import, export and play them."""

from __future__ import annotations

from pathlib import Path

import pytest

LAB_SKILLS = Path(__file__).resolve().parents[1] / "data" / "shl-skills"
FILES = sorted(LAB_SKILLS.glob("*.skill"))
EXPECTED_FILES = 26


def lab(name: str) -> Path:
    """The lab file ``name``; a failure (never a skip) if it is not there."""
    path = LAB_SKILLS / name
    if not path.is_file():
        pytest.fail(f"missing lab skill file {path} (tests/data/shl-skills)")
    return path
