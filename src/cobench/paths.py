"""Where cobench keeps its files on this machine (XDG base directories), and how it writes
them so that a crash never leaves half a file."""

from __future__ import annotations

import os
import uuid
from pathlib import Path


def data_dir() -> Path:
    """Per-user data directory: ``$XDG_DATA_HOME/cobench`` (``~/.local/share/cobench``)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "cobench"


def default_task_db(task_name: str) -> Path:
    """The task tree manager's database for a task, unless ``--db`` says otherwise."""
    return data_dir() / f"{task_name}.taskdb"


def file_in_the_way(folder: Path) -> Path | None:
    """The file that keeps ``folder`` from being a directory: ``folder`` itself or the
    nearest of its parents that exists, when that is not a directory; ``None`` when
    ``folder`` is a directory or can be created as one."""
    existing = next((path for path in (folder, *folder.parents) if path.exists()), None)
    return None if existing is None or existing.is_dir() else existing


def write_atomically(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` (UTF-8) so that a reader sees the old file or the whole new
    one: a temporary file in the same folder, flushed to disk, renamed over ``path``, and the
    rename made durable where the system allows (POSIX)."""
    temporary = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex}.tmp")
    try:
        with open(temporary, "x", encoding="utf-8") as file:
            file.write(text)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    try:  # make the rename itself durable (Windows cannot open a directory)
        descriptor = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass
    finally:
        os.close(descriptor)
