"""A plain clone is the whole project: no tracked file reaches for a folder beside the
repository (the ``shared`` folder the project started from, say)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUTSIDE = "shared"
PATTERNS = re.compile(
    "|".join(
        [
            rf"\.\./{OUTSIDE}\b",  # up and into it
            rf"(?<![\w.-]){OUTSIDE}/(?:data|paper|DESIGN)",  # a path into it
            rf"/\s*[\"']{OUTSIDE}[\"']",  # a pathlib join onto it
        ]
    )
)


def _tracked_text_files() -> list[Path]:
    names = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True, timeout=60
    ).stdout.split()
    files = []
    for name in names:
        path = ROOT / name
        if path.is_file() and b"\0" not in path.read_bytes()[:4096]:
            files.append(path)
    return files


def test_no_tracked_file_names_a_path_outside_the_repository() -> None:
    found = []
    for path in _tracked_text_files():
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if PATTERNS.search(line):
                found.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert not found, "paths outside the repository:\n" + "\n".join(found)


def test_the_check_sees_each_way_of_naming_the_folder_beside() -> None:
    for line in [
        "see ../" + OUTSIDE + "/notes.md",
        "cobench skill import " + OUTSIDE + "/data/x.skill",
        'SHL = REPO.parent / "' + OUTSIDE + '" / "data"',
        'X = Path(__file__).parents[2].parent / "' + OUTSIDE + '"',
    ]:
        assert PATTERNS.search(line), line
    for line in ["tests/data/shl-skills/x.skill", "a shared secret", "shared_memory/ok"]:
        assert not PATTERNS.search(line), line
