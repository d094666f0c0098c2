"""Task definitions shipped with the package (``cobench/data/tasks/``), and loading by name
or path."""

from __future__ import annotations

import os
from importlib import resources
from importlib.resources.abc import Traversable

from cobench.tasks.definition import TaskDefinition
from cobench.tasks.errors import TaskDefinitionError
from cobench.tasks.model import ID_PATTERN
from cobench.tasks.parsing import SUFFIXES, load_definition, parse_text
from cobench.tasks.tree import TaskTree

_PACKAGE = "cobench.data"
_FOLDER = "tasks"


def _shipped_files() -> dict[str, Traversable]:
    folder = resources.files(_PACKAGE).joinpath(_FOLDER)
    found: dict[str, Traversable] = {}
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        stem, dot, suffix = entry.name.rpartition(".")
        if dot and f".{suffix}" in SUFFIXES and entry.is_file():
            found.setdefault(stem, entry)
    return found


def shipped_tasks() -> tuple[str, ...]:
    """Names of the task definitions shipped with the package, sorted."""
    return tuple(sorted(_shipped_files()))


def load_task_definition(name_or_path: str | os.PathLike[str]) -> TaskDefinition:
    """The definition named ``name_or_path`` if it is a bare name (an id such as
    ``construction``, no folder or suffix) of a shipped task; otherwise read it as a path."""
    if isinstance(name_or_path, str) and ID_PATTERN.fullmatch(name_or_path):
        entry = _shipped_files().get(name_or_path)
        if entry is None:
            raise TaskDefinitionError(
                f"no shipped task named {name_or_path!r}: expected one of "
                f"{list(shipped_tasks())}, or a path to a {'/'.join(sorted(SUFFIXES))} file"
            )
        fmt = SUFFIXES["." + entry.name.rpartition(".")[2]]
        source = f"{_PACKAGE.replace('.', '/')}/{_FOLDER}/{entry.name}"
        return parse_text(entry.read_text(encoding="utf-8"), fmt, source=source)
    return load_definition(name_or_path)


def load_task(name_or_path: str | os.PathLike[str]) -> TaskTree:
    """A fresh :class:`TaskTree` of a shipped task (bare name) or of a definition file."""
    return TaskTree(load_task_definition(name_or_path))
