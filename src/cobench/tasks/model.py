"""Vocabulary of the task tree: node kinds, statuses, ops, node specs and change records.

Specs (:class:`NodeSpec`) are immutable and say what a task *is*; the mutable part (status
and owner of each node) lives in :class:`cobench.tasks.tree.TaskTree`. Changes are
immutable records of accepted requests, ready to publish as events and to persist.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from cobench.tasks.errors import TaskDefinitionError

ID_PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")
"""What node ids and task names look like: letters, digits, ``_`` and ``-``, not starting with
a digit or ``-``, so they are safe in topic names, file names and URLs."""


class Kind(StrEnum):
    """What a node is: a composite that orders its children, or a leaf that runs a skill."""

    SEQUENCE = "sequence"
    """Composite whose children run one after another: each child requires the previous
    sibling to be done (an implicit precondition)."""

    PARALLEL = "parallel"
    """Composite whose children may run at the same time (subject to their preconditions)."""

    SKILL = "skill"
    """Leaf that runs one named skill."""

    @property
    def is_composite(self) -> bool:
        """True for ``sequence`` and ``parallel``."""
        return self is not Kind.SKILL


class Status(StrEnum):
    """Where a node is in its life cycle."""

    AVAILABLE = "available"
    """Unowned and not finished: in the pool, free to claim."""

    CLAIMED = "claimed"
    """Owned by an agent that has not started it yet (or that started none of it)."""

    ACTIVE = "active"
    """Owned and being worked on: it, or a descendant, was started."""

    DONE = "done"
    """Finished. Done is final: nothing makes a done node unfinished again."""

    FAILED = "failed"
    """A skill that its owner reported as failed; the owner may start it again or release
    it."""

    @property
    def is_finished(self) -> bool:
        """True only for ``done``; every other status is unfinished work."""
        return self is Status.DONE


class Op(StrEnum):
    """The requests an agent can make to the task tree."""

    CLAIM = "claim"
    """Take ownership of a node and its unfinished descendants."""

    RELEASE = "release"
    """Give a claim back: unfinished work returns to the pool."""

    START = "start"
    """Begin work on an owned node whose preconditions are done."""

    COMPLETE = "complete"
    """Report an owned node as done."""

    FAIL = "fail"
    """Report an owned skill as failed."""


def default_name(node_id: str) -> str:
    """Human label derived from an id: ``locate_blue`` -> ``Locate Blue``."""
    words = [w for w in re.split(r"[_\-]+", node_id) if w]
    return " ".join(w[:1].upper() + w[1:] for w in words) or node_id


def check_id(value: object, what: str, *, node: str | None = None) -> str:
    """Return ``value`` if it is a valid id, else raise :class:`TaskDefinitionError`."""
    if not isinstance(value, str):
        raise TaskDefinitionError(
            f"{what} must be a string, got {type(value).__name__} {value!r}", node=node
        )
    if not ID_PATTERN.fullmatch(value):
        raise TaskDefinitionError(
            f"{what} {value!r} is not a valid id: expected letters, digits, '_' or '-', "
            "starting with a letter or '_'",
            node=node,
        )
    return value


@dataclass(frozen=True, slots=True)
class NodeSpec:
    """One node of a task definition, with its subtree.

    Attributes:
        id: unique id in the task (see :data:`ID_PATTERN`).
        kind: ``sequence``, ``parallel`` or ``skill``.
        name: human label; empty means "derive from the id" (``push_blue`` -> ``Push Blue``).
        children: sub-nodes, in order; at least one for composites, none for skills.
        skill: the skill a leaf runs; ``None`` for composites.
        preconditions: ids of nodes that must be ``done`` before this node may become
            ``active`` (explicit ones only; a sequence adds the previous sibling implicitly,
            see :meth:`cobench.tasks.definition.TaskDefinition.preconditions`).
    """

    id: str
    kind: Kind
    name: str = ""
    children: tuple[NodeSpec, ...] = ()
    skill: str | None = None
    preconditions: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        check_id(self.id, "id")
        node = self.id
        if not isinstance(self.kind, Kind):
            raise TaskDefinitionError(f"kind must be a Kind, got {self.kind!r}", node=node)
        if not isinstance(self.name, str):
            raise TaskDefinitionError(f"name must be a string, got {self.name!r}", node=node)
        if not self.name.strip():
            object.__setattr__(self, "name", default_name(self.id))
        self._check_children()
        self._check_skill()
        self._check_preconditions()

    def _check_children(self) -> None:
        if not isinstance(self.children, tuple) or not all(
            isinstance(c, NodeSpec) for c in self.children
        ):
            raise TaskDefinitionError(
                f"children must be a tuple of NodeSpec, got {self.children!r}", node=self.id
            )
        if self.kind.is_composite and not self.children:
            raise TaskDefinitionError(
                f"{self.kind.value} node has no children: a composite needs at least one child",
                node=self.id,
            )
        if not self.kind.is_composite and self.children:
            raise TaskDefinitionError(
                "skill node has children: a skill is a leaf; use a sequence or parallel node to "
                "group nodes",
                node=self.id,
            )

    def _check_skill(self) -> None:
        if self.kind.is_composite:
            if self.skill is not None:
                raise TaskDefinitionError(
                    f"{self.kind.value} node names a skill ({self.skill!r}): only kind 'skill' "
                    "runs a skill; remove 'skill' or make it a skill leaf",
                    node=self.id,
                )
            return
        if not isinstance(self.skill, str) or not self.skill.strip():
            raise TaskDefinitionError(
                f"skill node needs a 'skill' naming the skill it runs (a non-empty string), "
                f"got {self.skill!r}",
                node=self.id,
            )

    def _check_preconditions(self) -> None:
        if not isinstance(self.preconditions, tuple):
            raise TaskDefinitionError(
                f"preconditions must be a tuple of node ids, got {self.preconditions!r}",
                node=self.id,
            )
        seen: set[str] = set()
        for pre in self.preconditions:
            check_id(pre, "precondition", node=self.id)
            if pre in seen:
                raise TaskDefinitionError(
                    f"precondition {pre!r} is listed twice: list each node once", node=self.id
                )
            if pre == self.id:
                raise TaskDefinitionError(
                    "node requires itself: a precondition must name another node", node=self.id
                )
            seen.add(pre)

    @property
    def is_composite(self) -> bool:
        """True for ``sequence`` and ``parallel`` nodes."""
        return self.kind.is_composite


@dataclass(frozen=True, slots=True)
class NodeState:
    """The status and owner of one node after a change."""

    node: str
    status: Status
    owner: str | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form: ``{"node", "status", "owner"}``."""
        return {"node": self.node, "status": self.status.value, "owner": self.owner}


@dataclass(frozen=True, slots=True)
class Change:
    """An accepted request and what it changed, in tree order (pre-order).

    Attributes:
        op, node, agent: the request.
        version: the tree's version after this change (one more than before).
        changes: every node whose status or owner changed, with its new status and owner.
    """

    op: Op
    node: str
    agent: str
    version: int
    changes: tuple[NodeState, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form, for events and the persistent log."""
        return {
            "op": self.op.value,
            "node": self.node,
            "agent": self.agent,
            "version": self.version,
            "changes": [c.to_dict() for c in self.changes],
        }
