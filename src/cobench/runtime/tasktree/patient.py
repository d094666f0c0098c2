"""A task tree client that outlasts a manager restart: nothing acknowledged lost, nothing
applied twice.

The manager persists every accepted change to SQLite, with the request's id, before it
answers, and answers a repeated id with the first answer (``TaskTreeManager``). So a request
whose answer never came (the manager was killed, the link dropped) is simply asked again with
the same id until a manager answers: if the first one had applied it, the restarted manager
says so from disk; if not, it is applied now. Either way the executive's beliefs and the
tree agree when the call returns.
"""

from __future__ import annotations

import logging
import time
import uuid
from collections.abc import Callable
from typing import Any

from cobench.runtime.bus import ServiceUnavailableError
from cobench.runtime.tasktree.client import TaskTreeClient
from cobench.runtime.tasktree.ops import TaskTreeOps

log = logging.getLogger(__name__)


class PatientTaskTree(TaskTreeOps):
    """The ``TaskTree`` methods over a :class:`TaskTreeClient`, each asked again (same
    request id) while the manager does not answer, for up to ``patience`` seconds.

    Refusals (``TaskTreeError``) are raised at once: the manager answered. ``request_ids``
    makes each request's id (random by default; a resumable simulator's come from its
    journal, so a replayed request has its first id).
    """

    def __init__(
        self,
        client: TaskTreeClient,
        *,
        patience: float = 120.0,
        request_ids: Callable[[], str] | None = None,
    ) -> None:
        self.client = client
        self.patience = patience
        self.request_ids = request_ids or (lambda: uuid.uuid4().hex)
        self.retries = 0
        """Requests that had to be asked again."""

    def _patiently(self, what: str, call: Any) -> Any:
        deadline = time.monotonic() + self.patience
        while True:
            try:
                return call()
            except ServiceUnavailableError:
                if time.monotonic() >= deadline:
                    raise
                self.retries += 1
                log.warning("task tree manager did not answer %s; asking again", what)

    def apply(self, op: str, node: str, agent: str) -> int:
        """``op`` on ``node`` by ``agent`` under one request id, however often it is asked."""
        request_id = self.request_ids()
        return int(
            self._patiently(
                f"{op} {node}",
                lambda: self.client.apply(op, node, agent, request_id=request_id),
            )
        )

    def snapshot(self) -> dict[str, Any]:
        """The manager's snapshot, asked under one nonce from ``request_ids`` when the client
        checks the manager's signature (the same in a replay)."""
        nonce = self.request_ids() if self.client.manager is not None else None
        return dict(self._patiently("a snapshot", lambda: self.client.snapshot(nonce=nonce)))

    def close(self) -> None:
        """Close the client."""
        self.client.close()
