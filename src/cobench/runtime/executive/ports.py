"""The executive's boundary: what it needs of a task tree, what the rest of an episode sees of
it, and the shapes of what it reports and is told.

An episode talks to a robot's executive only through :class:`ExecutiveView`, so the executive
can run in this process or in another one behind a proxy; the executive talks to the task tree
only through :class:`TaskTreePort`, so the tree can be the local one or a manager's client.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from cobench.planning import Decision, Observation
from cobench.runtime.executive.jobs import Work
from cobench.runtime.executive.senses import Senses

Event = dict[str, Any]
"""``{"t", "agent", "type", "node", ...}``: one thing the executive did or saw."""

GoalCheck = Callable[[str], "bool | None"]
"""``node -> True`` (its goal holds in the world), ``False`` (it does not) or ``None`` (no
predicate for it: trust the skill)."""

DecisionHook = Callable[[Observation, Decision], None]
"""Called with each decision and the observation it was made from, before it is acted on
(a recorder publishes both, so a replay can make the decision again)."""


class Report(Protocol):
    """Records one event: its type, the node it concerns (``None``: none) and its details."""

    def __call__(self, kind: str, node: str | None, **extra: Any) -> None: ...


class TaskTreePort(Protocol):
    """What the executive needs of a task tree: ``TaskTree`` and ``TaskTreeClient`` both."""

    def claim(self, node: str, agent: str) -> object: ...
    def release(self, node: str, agent: str) -> object: ...
    def start(self, node: str, agent: str) -> object: ...
    def complete(self, node: str, agent: str) -> object: ...
    def fail(self, node: str, agent: str) -> object: ...
    def snapshot(self) -> dict[str, Any]: ...


class ExecutiveView(Protocol):
    """What the rest of an episode sees of a robot's executive, wherever it runs: this
    process's :class:`~cobench.runtime.executive.CooperativeExecutive`, or a proxy of one in
    another process (``cobench.runtime.distributed.RemoteExecutive``)."""

    @property
    def events(self) -> list[Event]:
        """Everything done or seen, oldest first."""
        ...

    @property
    def executing(self) -> str | None:
        """The skill node being executed for the task, if any."""
        ...

    @property
    def done_order(self) -> list[str]:
        """Skill nodes completed by executing them, in order."""
        ...

    def job(self, arm: str) -> tuple[Work, str | None] | None:
        """What ``arm`` is doing: (work, node), or ``None`` when idle."""
        ...

    def tick(self, senses: Senses) -> list[Event]:
        """One control cycle; the events it produced."""
        ...
