"""Where cobench keeps its files on this machine (XDG base directories)."""

from __future__ import annotations

import os
from pathlib import Path


def data_dir() -> Path:
    """Per-user data directory: ``$XDG_DATA_HOME/cobench`` (``~/.local/share/cobench``)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "cobench"


def default_task_db(task_name: str) -> Path:
    """The task tree manager's database for a task, unless ``--db`` says otherwise."""
    return data_dir() / f"{task_name}.taskdb"
