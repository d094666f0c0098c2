"""Client of the task tree manager: the methods of ``TaskTree``, answered by the manager.

Refusals raise the same ``TaskTreeError`` subclasses as the local tree, so code written against
``TaskTree`` works against a remote manager unchanged. Each request carries a fresh
``request_id``; a call that times out can be retried with the same id without risk of
applying it twice.

A client given agent ``keys`` signs each request with its agent's key, for a manager that
authenticates agents (``cobench.runtime.auth``), and acts for no agent it has no key for.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable, Mapping
from typing import Any

import msgspec

from cobench.runtime.auth import check_key, sign
from cobench.runtime.bus import DEFAULT_TIMEOUT, Bus
from cobench.runtime.codec import decode, encode
from cobench.runtime.identity import ServerVerifier
from cobench.runtime.tasktree.manager import ADJUST, GET
from cobench.runtime.tasktree.messages import AdjustReply, AdjustRequest, GetReply, GetRequest
from cobench.runtime.tasktree.ops import TaskTreeOps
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


class UnauthenticatedError(TaskTreeError):
    """The manager authenticates agents and the request was not signed with the agent's key
    (or was stale, or a replay of a refused one); nothing changed."""

    code = "unauthenticated"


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
        UnauthenticatedError,
    )
}


def sign_request(request: AdjustRequest, key: str, *, issued: float) -> AdjustRequest:
    """``request`` signed with its agent's ``key`` at wall-clock second ``issued`` (it must
    have a ``request_id``)."""
    unsigned = msgspec.structs.replace(request, issued=issued, mac=None)
    return msgspec.structs.replace(unsigned, mac=sign(key, unsigned))


def _checked_keys(keys: Mapping[str, str] | None) -> dict[str, str] | None:
    """A copy of ``keys``, each checked to look like an agent key (ValueError if not)."""
    return None if keys is None else {agent: check_key(key, agent) for agent, key in keys.items()}


class TaskTreeClient(TaskTreeOps):
    """Talks to a ``TaskTreeManager`` over any bus.

    Args:
        bus: the bus the manager serves on.
        timeout: seconds to wait for each answer.
        owns_bus: close the bus with the client (as ``connect`` does).
        keys: agent id to agent key (``cobench agent-key``): requests for these agents are
            signed, and requests for any other agent refused before they are sent. None:
            requests are sent unsigned, for a manager that does not authenticate agents.
        clock: wall-clock seconds, stamped on signed requests (``time.time``).
        manager: the manager's public key (``cobench.runtime.identity``): only answers it
            signed, for the very request, are taken; one from any other server is refused
            (logged) and the call waits for the manager's. None: any answer is taken.
    """

    def __init__(
        self,
        bus: Bus,
        *,
        timeout: float = DEFAULT_TIMEOUT,
        owns_bus: bool = False,
        keys: Mapping[str, str] | None = None,
        clock: Callable[[], float] = time.time,
        manager: ServerVerifier | None = None,
    ):
        self.bus = bus
        self.manager = manager
        self.timeout = timeout
        self.clock = clock
        self._owns_bus = owns_bus
        self._keys = _checked_keys(keys)

    @classmethod
    def connect(
        cls,
        endpoint: str,
        *,
        token: str | None = None,
        timeout: float = DEFAULT_TIMEOUT,
        keys: Mapping[str, str] | None = None,
        manager: ServerVerifier | None = None,
    ) -> TaskTreeClient:
        """A client over Zenoh, connected to the manager's ``endpoint`` (``tcp/127.0.0.1:7447``)."""
        from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

        checked = _checked_keys(keys)  # a bad key fails before connecting
        bus = ZenohBus(ZenohOptions(connect=(endpoint,), token=token, connect_timeout=timeout))
        return cls(bus, timeout=timeout, owns_bus=True, keys=checked, manager=manager)

    @property
    def agents(self) -> frozenset[str] | None:
        """The agents this client signs for; None when it signs nothing."""
        return None if self._keys is None else frozenset(self._keys)

    # -- requests -------------------------------------------------------------------------

    def apply(self, op: str, node: str, agent: str, *, request_id: str | None = None) -> int:
        """Ask for ``op`` on ``node`` by ``agent``; the new version, or the refusal raised.

        With ``keys``, the request is signed with ``agent``'s key (ValueError, before anything
        is sent, if this client has none)."""
        request = AdjustRequest(
            op=op,  # type: ignore[arg-type]  # checked by the manager, refused if unknown
            node=node,
            agent=agent,
            request_id=request_id or uuid.uuid4().hex,
        )
        if self._keys is not None:
            key = self._keys.get(agent)
            if key is None:
                held = ", ".join(repr(a) for a in sorted(self._keys)) or "none"
                raise ValueError(
                    f"{op} {node!r} by agent {agent!r} not sent: this client has no key for "
                    f"agent {agent!r} (it signs for {held}); give it that agent's key "
                    f"(`cobench agent-key {agent}`) or act as one of those"
                )
            request = sign_request(request, key, issued=self.clock())
        reply = self._adjust(encode(request))
        if reply.ok:
            return reply.version
        error = _ERRORS.get(reply.code, TaskTreeError)
        raise error(reply.reason or reply.error, op=op, node=node, agent=agent)

    def _adjust(self, payload: bytes) -> AdjustReply:
        return decode(self._call(ADJUST, payload), AdjustReply)

    def _call(self, service: str, payload: bytes) -> bytes:
        """The manager's answer (``UnacceptedReplyError`` if only other servers answered)."""
        if self.manager is None:
            return self.bus.call(service, payload, self.timeout)
        accept = self.manager.accepts_reply(service, payload)
        return self.bus.call(service, payload, self.timeout, accept=accept)

    # -- queries --------------------------------------------------------------------------

    def snapshot(self, *, nonce: str | None = None) -> dict[str, Any]:
        """The manager's last persisted snapshot. A client that checks the manager's
        signature asks with a ``nonce`` (a fresh one unless given), so an old signed answer
        cannot pass for this one."""
        if nonce is None and self.manager is not None:
            nonce = uuid.uuid4().hex
        request = b"{}" if nonce is None else encode(GetRequest(nonce=nonce))
        reply = decode(self._call(GET, request), GetReply)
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
