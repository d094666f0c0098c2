"""The ``TaskTree`` request methods over one ``apply``, for the task trees that run elsewhere.

A task tree manager takes every change as one request, ``(op, node, agent)``; the clients of
it (:class:`~cobench.runtime.tasktree.client.TaskTreeClient`,
:class:`~cobench.runtime.tasktree.patient.PatientTaskTree`) send that request in their own way
and answer with the tree's new version. :class:`TaskTreeOps` turns ``apply`` into the named
methods of the local ``cobench.tasks.TaskTree``, so code written against it (the executive,
the simulated person) runs on a client unchanged.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any


class TaskTreeOps(ABC):
    """``claim``, ``release``, ``start``, ``complete`` and ``fail``, each one ``apply``.

    A subclass sends the request (``apply``) and reads the tree (``snapshot``); refusals are
    the ``TaskTreeError`` subclasses the local tree raises.
    """

    @abstractmethod
    def apply(self, op: str, node: str, agent: str) -> int:
        """Ask for ``op`` on ``node`` by ``agent``; the new version, or the refusal raised."""

    @abstractmethod
    def snapshot(self) -> dict[str, Any]:
        """The tree as the manager last persisted it."""

    def claim(self, node: str, agent: str) -> int:
        """Claim ``node`` and its unfinished descendants for ``agent``."""
        return self.apply("claim", node, agent)

    def release(self, node: str, agent: str) -> int:
        """Give back a claim; unfinished work returns to the pool."""
        return self.apply("release", node, agent)

    def start(self, node: str, agent: str) -> int:
        """Mark an owned node active (its preconditions must be done)."""
        return self.apply("start", node, agent)

    def complete(self, node: str, agent: str) -> int:
        """Mark an owned node done."""
        return self.apply("complete", node, agent)

    def fail(self, node: str, agent: str) -> int:
        """Mark an owned skill node failed."""
        return self.apply("fail", node, agent)
