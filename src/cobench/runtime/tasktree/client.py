"""Client of the task tree manager: the methods of ``TaskTree``, answered by the manager.

Refusals raise the same ``TaskTreeError`` subclasses as the local tree, so code written against
``TaskTree`` works against a remote manager unchanged. Each request carries a fresh
``request_id``; a call that times out can be retried with the same id without risk of
applying it twice.
"""

from __future__ import annotations

import uuid
from typing import Any

from cobench.runtime.bus import DEFAULT_TIMEOUT, Bus
from cobench.runtime.codec import decode, encode
from cobench.runtime.tasktree.manager import ADJUST, GET
from cobench.runtime.tasktree.messages import AdjustReply, AdjustRequest, GetReply
from cobench.tasks import (
    AlreadyClaimedError,
    InvalidRequestError,
    InvalidTransitionError,
    NotOwnerError,
    PreconditionError,
    Status,
    TaskTreeError,
    UnknownNodeError,
)


class NotPersistedError(TaskTreeError):
    """The manager could not write the change to disk, so it did not make it; retry later."""

    code = "not_persisted"


_ERRORS: dict[str, type[TaskTreeError]] = {
    cls.code: cls
    for cls in (
        InvalidRequestError,
        UnknownNodeError,
        NotOwnerError,
        AlreadyClaimedError,
        PreconditionError,
        InvalidTransitionError,
        NotPersistedError,
    )
}


class TaskTreeClient:
    """Talks to a ``TaskTreeManager`` over any bus.

    Args:
        bus: the bus the manager serves on.
        timeout: seconds to wait for each answer.
        owns_bus: close the bus with the client (as ``connect`` does).
    """

    def __init__(self, bus: Bus, *, timeout: float = DEFAULT_TIMEOUT, owns_bus: bool = False):
        self.bus = bus
        self.timeout = timeout
        self._owns_bus = owns_bus

    @classmethod
    def connect(
        cls, endpoint: str, *, token: str | None = None, timeout: float = DEFAULT_TIMEOUT
    ) -> TaskTreeClient:
        """A client over Zenoh, connected to the manager's ``endpoint`` (``tcp/127.0.0.1:7447``)."""
        from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

        bus = ZenohBus(ZenohOptions(connect=(endpoint,), token=token, connect_timeout=timeout))
        return cls(bus, timeout=timeout, owns_bus=True)

    # -- requests -------------------------------------------------------------------------

    def apply(self, op: str, node: str, agent: str, *, request_id: str | None = None) -> int:
        """Ask for ``op`` on ``node`` by ``agent``; the new version, or the refusal raised."""
        request = AdjustRequest(
            op=op,  # type: ignore[arg-type]  # checked by the manager, refused if unknown
            node=node,
            agent=agent,
            request_id=request_id or uuid.uuid4().hex,
        )
        reply = self._adjust(encode(request))
        if reply.ok:
            return reply.version
        error = _ERRORS.get(reply.code, TaskTreeError)
        raise error(reply.reason or reply.error, op=op, node=node, agent=agent)

    def _adjust(self, payload: bytes) -> AdjustReply:
        return decode(self.bus.call(ADJUST, payload, self.timeout), AdjustReply)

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

    # -- queries --------------------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """The manager's last persisted snapshot."""
        reply = decode(self.bus.call(GET, b"{}", self.timeout), GetReply)
        if not reply.ok:
            raise RuntimeError(f"task tree manager refused the snapshot request: {reply.error}")
        return reply.snapshot

    @property
    def version(self) -> int:
        """Version of the manager's tree."""
        return int(self.snapshot()["version"])

    def node(self, node: str) -> dict[str, Any]:
        """One node of the snapshot (with its children); ``UnknownNodeError`` if absent."""
        stack = [self.snapshot()["root"]]
        while stack:
            entry = stack.pop()
            if entry["id"] == node:
                return dict(entry)
            stack.extend(entry.get("children", ()))
        raise UnknownNodeError("no such node in the task tree", op="get", node=node, agent="")

    def owner(self, node: str) -> str | None:
        """The agent that owns ``node``, or None."""
        owner = self.node(node)["owner"]
        return None if owner is None else str(owner)

    def status(self, node: str) -> Status:
        """The status of ``node``."""
        return Status(self.node(node)["status"])

    def close(self) -> None:
        """Close the bus if this client opened it."""
        if self._owns_bus:
            self.bus.close()

    def __enter__(self) -> TaskTreeClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
