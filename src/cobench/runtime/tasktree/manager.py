"""The task tree manager node: the one owner of the tree, serialising every request.

Requests arrive on ``/task_tree/adjust`` from any number of agents, are queued, and a single
worker applies them in arrival order. Accepted changes are written to SQLite in one
transaction per batch (group commit) and only then answered, so nothing acknowledged is ever
lost. After each batch the manager publishes every change on ``/task_tree/events`` (with its
version) and the new snapshot on ``/task_tree/state``. ``/task_tree/get`` returns the last
persisted snapshot.

With an ``AgentAuthenticator``, every adjust request must be signed with its agent's key
(``cobench.runtime.auth``); one that is not is answered ``code="unauthenticated"`` before it
reaches the tree, and is neither applied nor persisted.

With a ``ServerKey`` (``cobench.runtime.identity``), the manager signs every reply (bound to
its request) and every message it publishes, so clients holding its public key refuse a rogue
that answers or publishes in its place.
"""

from __future__ import annotations

import logging
import queue
import threading
from dataclasses import dataclass
from typing import Any

from cobench.runtime.auth import AgentAuthenticator, AuthenticationError
from cobench.runtime.bus import Bus, Reply, Subscription
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.identity import ServerKey
from cobench.runtime.tasktree.messages import (
    MAX_REQUEST_BYTES,
    AdjustReply,
    AdjustRequest,
    GetReply,
    GetRequest,
)
from cobench.runtime.tasktree.store import TaskStore
from cobench.tasks import Change, TaskDefinition, TaskTreeError

log = logging.getLogger(__name__)

ADJUST = "/task_tree/adjust"
GET = "/task_tree/get"
STATE = "/task_tree/state"
EVENTS = "/task_tree/events"


@dataclass(frozen=True, slots=True)
class _Pending:
    request: AdjustRequest
    payload: bytes
    reply: Reply


_STOP = object()


class TaskTreeManager:
    """Serves one task tree on a bus, persisting to a ``TaskStore``.

    Args:
        definition: the task.
        store: its database; an existing one restores the tree as last acknowledged.
        bus: where to serve and publish.
        max_batch: most requests applied and committed together.
        authenticator: when given, only requests signed with their agent's key are served.
        signer: when given, every reply and message is signed with this key.
    """

    def __init__(
        self,
        definition: TaskDefinition,
        store: TaskStore,
        bus: Bus,
        *,
        max_batch: int = 256,
        authenticator: AgentAuthenticator | None = None,
        signer: ServerKey | None = None,
    ) -> None:
        self.definition = definition
        self.signer = signer
        self.store = store
        self.bus = bus
        self.max_batch = max_batch
        self.authenticator = authenticator
        self._tree = store.open_tree(definition)
        self._snapshot_lock = threading.Lock()
        self._snapshot = self._tree.snapshot()
        self._get_reply: tuple[dict[str, Any], bytes] | None = None
        """The last snapshot a get was answered with and that encoded answer."""
        self._queue: queue.SimpleQueue[_Pending | object] = queue.SimpleQueue()
        self._services: list[Subscription] = []
        self._worker: threading.Thread | None = None

    @property
    def version(self) -> int:
        """Version of the last persisted change."""
        with self._snapshot_lock:
            return int(self._snapshot["version"])

    def snapshot(self) -> dict[str, Any]:
        """The last persisted snapshot."""
        with self._snapshot_lock:
            return self._snapshot

    def start(self) -> TaskTreeManager:
        """Serve the services and publish the current state."""
        if self._worker is not None:
            raise RuntimeError("the manager is already running")
        self._worker = threading.Thread(target=self._work, name="task-tree-manager", daemon=True)
        self._worker.start()
        self._services = [
            self.bus.serve(ADJUST, self._on_adjust),
            self.bus.serve(GET, self._on_get),
        ]
        self._publish(STATE, encode(self.snapshot()))
        log.info("serving task %r at version %d", self.definition.name, self.version)
        return self

    def stop(self) -> None:
        """Stop serving; requests already queued are still answered."""
        for service in self._services:
            service.close()
        self._services = []
        if self._worker is not None:
            self._queue.put(_STOP)
            self._worker.join()
            self._worker = None

    def __enter__(self) -> TaskTreeManager:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- requests -------------------------------------------------------------------------

    def _on_adjust(self, payload: bytes, reply: Reply) -> None:
        try:
            request = decode(payload, AdjustRequest, max_bytes=MAX_REQUEST_BYTES)
        except MessageError as error:
            reply(self._signed(ADJUST, payload, encode(self._invalid(str(error)))))
            return
        self._queue.put(_Pending(request, payload, reply))

    def _on_get(self, payload: bytes, reply: Reply) -> None:
        try:
            decode(payload or b"{}", GetRequest, max_bytes=MAX_REQUEST_BYTES)
        except MessageError as error:
            refusal = GetReply(ok=False, version=self.version, snapshot={}, error=str(error))
            reply(self._signed(GET, payload, encode(refusal)))
            return
        reply(self._signed(GET, payload, self._encoded_snapshot()))

    def _signed(self, service: str, request: bytes, answer: bytes) -> bytes:
        """``answer`` to ``request``, signed if the manager signs."""
        if self.signer is None:
            return answer
        return self.signer.sign_reply(service, request, answer)

    def _publish(self, topic: str, message: bytes) -> None:
        """Publish ``message``, signed if the manager signs."""
        if self.signer is not None:
            message = self.signer.sign_message(topic, message)
        self.bus.publish(topic, message)

    def _encoded_snapshot(self) -> bytes:
        """The get reply for the last persisted snapshot, encoded once per snapshot: every
        persisted change replaces the snapshot object (it is never changed in place), so the
        object's identity says whether the encoding is still the snapshot's."""
        snapshot = self.snapshot()
        cached = self._get_reply
        if cached is not None and cached[0] is snapshot:
            return cached[1]
        encoded = encode(GetReply(ok=True, version=int(snapshot["version"]), snapshot=snapshot))
        self._get_reply = (snapshot, encoded)
        return encoded

    def _invalid(self, error: str) -> AdjustReply:
        return AdjustReply(
            ok=False,
            error=f"invalid request: {error}; expected {{'op': one of claim, release, start, "
            "complete, fail, 'node': node id, 'agent': agent id}",
            version=self.version,
            code="invalid_request",
            reason=error,
        )

    def _work(self) -> None:
        while True:
            first = self._queue.get()
            if first is _STOP:
                return
            batch = [first]
            while len(batch) < self.max_batch:
                try:
                    batch.append(self._queue.get_nowait())
                except queue.Empty:
                    break
            stop = _STOP in batch
            pending = [item for item in batch if isinstance(item, _Pending)]
            try:
                self._process(pending)
            except Exception:
                log.exception("task tree manager failed on a batch of %d", len(pending))
            if stop:
                return

    def _process(self, batch: list[_Pending]) -> None:
        answers: list[AdjustReply] = []
        accepted: list[tuple[Change, str | None]] = []
        seen: dict[str, tuple[int, str, str, str]] = {}
        refused: list[str] = []  # authentic requests the tree refused in this batch
        for item in batch:
            request = item.request
            if self.authenticator is not None:
                try:
                    self.authenticator.check(request)
                except AuthenticationError as error:
                    answers.append(self._unauthenticated(request, str(error)))
                    continue
            earlier = self._earlier(request.request_id, seen)
            if earlier is not None:
                answers.append(self._retry_answer(request, earlier))
                continue
            try:
                change = self._tree.apply(request.op, request.node, request.agent)
            except TaskTreeError as error:
                answers.append(
                    AdjustReply(
                        ok=False,
                        error=str(error),
                        version=self._tree.version,
                        code=error.code,
                        reason=error.reason,
                    )
                )
                if self.authenticator is not None and request.request_id is not None:
                    self.authenticator.refused(request, error.code)
                    refused.append(request.request_id)
                continue
            accepted.append((change, request.request_id))
            if request.request_id is not None:
                seen[request.request_id] = (change.version, request.op, request.node, request.agent)
            answers.append(AdjustReply(ok=True, version=change.version))
        try:
            self.store.append(accepted)
        except Exception as error:
            log.exception("could not persist %d change(s); rolling back", len(accepted))
            self._tree = self.store.open_tree(self.definition)
            # Refusals in this batch may have been judged against the changes just lost, so
            # nothing of the batch stands: every request is answered as not done.
            failed = AdjustReply(
                ok=False,
                error=f"not persisted, nothing changed (retry): {error}",
                version=self._tree.version,
                code="not_persisted",
                reason=str(error),
            )
            answers = [failed] * len(batch)
            accepted = []
            if self.authenticator is not None:  # answered "retry", so they may come again
                self.authenticator.forget(refused)
        if accepted:
            snapshot = self._tree.snapshot()
            with self._snapshot_lock:
                self._snapshot = snapshot
        for item, answer in zip(batch, answers, strict=True):
            try:
                item.reply(self._signed(ADJUST, item.payload, encode(answer)))
            except Exception:
                log.exception("could not answer a request (the caller may be gone)")
        for change, _ in accepted:
            self._publish(EVENTS, encode(change.to_dict()))
        if accepted:
            self._publish(STATE, encode(snapshot))

    def _unauthenticated(self, request: AdjustRequest, reason: str) -> AdjustReply:
        return AdjustReply(
            ok=False,
            error=f"{request.op} {request.node!r} by agent {request.agent!r} refused: {reason}",
            version=self._tree.version,
            code="unauthenticated",
            reason=reason,
        )

    def _earlier(
        self, request_id: str | None, seen: dict[str, tuple[int, str, str, str]]
    ) -> tuple[int, str, str, str] | None:
        """The accepted request that had this id: in this batch, or already on disk."""
        if request_id is None:
            return None
        if request_id in seen:
            return seen[request_id]
        return self.store.request(request_id)

    def _retry_answer(
        self, request: AdjustRequest, earlier: tuple[int, str, str, str]
    ) -> AdjustReply:
        """A retry gets the original answer; a different request reusing the id is refused."""
        version, op, node, agent = earlier
        if (op, node, agent) == (request.op, request.node, request.agent):
            return AdjustReply(ok=True, version=version)
        reason = (
            f"request_id {request.request_id!r} was already used by {op} {node!r} by {agent!r} "
            f"(version {version}); use a fresh id for every new request"
        )
        return AdjustReply(
            ok=False,
            error=f"invalid request: {reason}",
            version=self._tree.version,
            code="invalid_request",
            reason=reason,
        )
