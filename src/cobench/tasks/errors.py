"""Errors of the task tree: malformed definitions, refused requests and bad snapshots.

All of them are ``ValueError`` subclasses, so callers that only care about "bad input" can
catch one type. Every message says what was wrong and what was expected.
"""

from __future__ import annotations

from typing import ClassVar


class TaskDefinitionError(ValueError):
    """A task definition is malformed.

    Attributes:
        detail: what was wrong and what was expected.
        node: id of the offending node, or ``None`` when the problem is not in one node.
        where: location of the offending entry in the document (e.g. ``root.children[1]``),
            used when the node has no usable id.
        source: the file the definition was read from, or ``None``.
    """

    def __init__(
        self,
        detail: str,
        *,
        node: str | None = None,
        where: str | None = None,
        source: str | None = None,
    ) -> None:
        self.detail = detail
        self.node = node
        self.where = where
        self.source = source
        super().__init__(self._message())

    def _message(self) -> str:
        parts: list[str] = []
        if self.source:
            parts.append(self.source)
        if self.node is not None and self.where is not None:
            parts.append(f"node {self.node!r} (at {self.where})")
        elif self.node is not None:
            parts.append(f"node {self.node!r}")
        elif self.where is not None:
            parts.append(f"at {self.where}")
        parts.append(self.detail)
        return ": ".join(parts)

    def with_source(self, source: str) -> TaskDefinitionError:
        """The same error, naming the file it came from."""
        return TaskDefinitionError(self.detail, node=self.node, where=self.where, source=source)


class SnapshotError(ValueError):
    """A snapshot does not describe a valid state of the given task definition."""


class TaskTreeError(ValueError):
    """A request to the task tree was refused; the tree is unchanged.

    Attributes:
        code: a short stable name of the refusal kind, for replies and logs.
        op, node, agent: the refused request, as given.
        reason: what was wrong and what is expected, without the request prefix.
    """

    code: ClassVar[str] = "refused"

    def __init__(self, reason: str, *, op: str, node: object, agent: object) -> None:
        self.reason = reason
        self.op = op
        self.node = node
        self.agent = agent
        super().__init__(f"{op} {node!r} by agent {agent!r} refused: {reason}")


class InvalidRequestError(TaskTreeError):
    """The request itself is malformed: unknown op, or an agent id that is not a non-empty
    string."""

    code = "invalid_request"


class UnknownNodeError(TaskTreeError):
    """The request names a node that is not in the tree."""

    code = "unknown_node"


class NotOwnerError(TaskTreeError):
    """The agent does not own the node it asks to release, start, complete or fail."""

    code = "not_owner"


class AlreadyClaimedError(TaskTreeError):
    """A claim touches a node (or descendant) that another claim already holds."""

    code = "already_claimed"


class PreconditionError(TaskTreeError):
    """The node may not become active or done yet: some precondition is not done."""

    code = "precondition"


class InvalidTransitionError(TaskTreeError):
    """The node's status does not allow the requested change (e.g. starting a done node)."""

    code = "invalid_transition"
