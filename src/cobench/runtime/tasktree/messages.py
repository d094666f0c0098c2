"""Messages of the task tree services and topics (the shape of the authors' AdjustTaskTree).

``/task_tree/adjust``: request ``{"op", "node", "agent"}`` (plus an optional ``request_id``
that makes a retried request idempotent, and ``issued`` and ``mac``, the agent's signature,
which a manager that authenticates agents requires: see ``cobench.runtime.auth``), reply
``{"ok", "error", "version"}`` (plus ``code``, the kind of refusal, and ``reason``).
``/task_tree/get``: request ``{}``, reply with the snapshot. ``/task_tree/state`` carries
snapshots and ``/task_tree/events`` each change.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import msgspec

MAX_REQUEST_BYTES = 16 * 1024
"""A request larger than this is refused before it is parsed."""

AgentId = Annotated[str, msgspec.Meta(min_length=1, max_length=128, pattern=r"^[^\x00-\x1f\x7f]+$")]
RequestId = Annotated[str, msgspec.Meta(min_length=1, max_length=128)]
Mac = Annotated[str, msgspec.Meta(min_length=1, max_length=128, pattern=r"^[0-9a-f]+$")]

OPS = ("claim", "release", "start", "complete", "fail")


class AdjustRequest(msgspec.Struct, forbid_unknown_fields=True, frozen=True, omit_defaults=True):
    """Ask the manager to change the tree on behalf of ``agent``.

    Unset optional fields are left out of the encoding, so an unsigned request is what
    managers without authentication have always taken.
    """

    op: Literal["claim", "release", "start", "complete", "fail"]
    node: str  # any string: an unknown one is refused by the tree as unknown_node
    agent: AgentId
    request_id: RequestId | None = None
    issued: float | None = None  # wall-clock seconds when signed
    mac: Mac | None = None  # HMAC-SHA256 (hex) with the agent's key: cobench.runtime.auth.sign


class AdjustReply(msgspec.Struct, frozen=True, omit_defaults=False):
    """The manager's answer: ``ok`` with the new version, or the refusal and why."""

    ok: bool
    error: str = ""
    version: int = 0
    code: str = ""
    reason: str = ""


class GetRequest(msgspec.Struct, forbid_unknown_fields=True, frozen=True, omit_defaults=True):
    """Ask for the current, persisted snapshot. ``nonce`` makes the request unique, so that a
    signed answer (``cobench.runtime.identity``) cannot be replayed to a later request."""

    nonce: RequestId | None = None


class GetReply(msgspec.Struct, frozen=True):
    """The snapshot (``TaskTree.snapshot()``) with its version."""

    ok: bool
    version: int
    snapshot: dict[str, Any]
    error: str = ""
