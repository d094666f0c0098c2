"""ROS-style names of topics and services, and their Zenoh key expressions."""

from __future__ import annotations

import re

_NAME = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")


def check_name(name: object) -> str:
    """``name`` if it is a valid topic or service name (``/task_tree/state``), else ValueError."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(
            f"topic and service names look like '/task_tree/state' (slash-separated words of "
            f"letters, digits and '_', each not starting with a digit), got {name!r}"
        )
    return name


def zenoh_key(name: str) -> str:
    """The Zenoh key expression of a topic or service name: ``/a/b`` → ``a/b``."""
    return check_name(name)[1:]
