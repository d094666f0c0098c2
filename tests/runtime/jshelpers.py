"""Node.js with the JavaScript checks' packages (tests/js): Foxglove's and MCAP's own libraries
reading what cobench writes and serves. Shared by the runtime tests that run them."""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
from pathlib import Path

import pytest

JS = Path(__file__).resolve().parents[1] / "js"
"""The JavaScript checks: Foxglove's and MCAP's own libraries reading what cobench writes."""


def _node_tools() -> tuple[str, str]:
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        missing = " and ".join(n for n, p in (("node", node), ("npm", npm)) if p is None)
        reason = f"{missing} not found: install nodejs and npm (scripts/system-deps.sh)"
        if os.environ.get("CI") == "true":
            pytest.fail(f"the JavaScript checks need Node.js: {reason}")
        pytest.skip(reason)
    return node, npm


def node_with_packages() -> str:
    """``node``, with ``tests/js``'s locked packages installed (``npm ci``, once per lockfile);
    a test calling it is skipped without Node.js, and fails instead when ``CI`` is true."""
    node, npm = _node_tools()
    _install(npm)
    return node


@functools.cache
def _install(npm: str) -> None:
    lock = JS / "package-lock.json"
    digest = hashlib.sha256(lock.read_bytes()).hexdigest()
    stamp = JS / "node_modules" / ".cobench-lock-sha256"
    if not (stamp.is_file() and stamp.read_text() == digest):
        done = subprocess.run(
            [npm, "ci", "--no-audit", "--no-fund", "--ignore-scripts"],
            cwd=JS, capture_output=True, text=True, timeout=600, check=False,
        )  # fmt: skip
        assert done.returncode == 0, f"npm ci in {JS} failed:\n{done.stdout}\n{done.stderr}"
        stamp.write_text(digest)
