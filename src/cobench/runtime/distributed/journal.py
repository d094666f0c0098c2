"""The simulator's journal: every answer it got from the other nodes, so that a simulator
killed mid-episode can be started again and go on from the tick it died at.

The simulator node is deterministic given the answers to its calls (the executive's ticks,
the task tree manager's replies): the same seed and the same answers make the same world, to
the bit. :class:`JournalBus` wraps the node's bus and appends each answer to a file as it
comes. Opened on a journal that already has answers (the node was restarted), it first
*replays*: the episode runs again from its start at full speed, each call answered from the
journal (and checked to be the very request the journal answered), and none of the messages
the dead simulator had published is published again (the journal counts them). When the
journal runs out the bus goes live, at the state the dead simulator had reached; a call whose
answer was lost with the process is simply asked again, which the executive (same ``seq``)
and the manager (same request id: see :meth:`JournalBus.request_ids`) answer as before. A
message sent just before the kill, not yet counted, is sent again: once, with its own stamp.

The executive node keeps a journal too: besides the answers to its calls (the manager's
replies, the social force estimates it decided on: :meth:`JournalBus.recall`) it journals each
tick request it takes (:meth:`JournalBus.receive`), so that a new executive makes the dead
one's ticks again, from the same answers, and is where it was.

One JSON object per line: a header (``format``, the episode, a nonce), then one entry per
answered call (``service``, the request's digest, the reply in base64), ``{"received":
service, "payload": base64}`` for each request taken, ``{"published": n}`` after each message
sent, and ``{"ended": true}`` once the episode is over (:meth:`JournalBus.end`).
A line cut short by the kill is dropped. A journal of another episode, or of one that ended,
is refused, so a new run never replays an old one.
"""

from __future__ import annotations

import base64
import hashlib
import itertools
import json
import logging
import os
import threading
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cobench.runtime.bus import DEFAULT_TIMEOUT, Accept, Bus, ServiceHandler, Subscription

log = logging.getLogger(__name__)

FORMAT = "cobench-journal/1"


class JournalError(RuntimeError):
    """The journal cannot be used: unreadable, or written by another episode."""


class JournalDivergenceError(JournalError):
    """A replayed call is not the one the journal answered: the simulator did not play the
    same episode again (something in it is not deterministic)."""


def request_digest(payload: bytes) -> str:
    """A short digest of a request (the journal keeps the digest, not the request)."""
    return hashlib.blake2b(payload, digest_size=16).hexdigest()


@dataclass(frozen=True)
class Entry:
    """One answered call."""

    service: str
    request: str
    """:func:`request_digest` of the request."""
    reply: bytes

    def to_line(self) -> bytes:
        """The entry as a journal line."""
        record = {
            "service": self.service,
            "request": self.request,
            "reply": base64.b64encode(self.reply).decode("ascii"),
        }
        return _line(record)

    @classmethod
    def from_record(cls, record: Any) -> Entry:
        """An entry from its decoded line; ``ValueError`` if it is not one."""
        if not isinstance(record, dict) or set(record) != {"service", "request", "reply"}:
            raise ValueError(f"expected an object with service, request, reply, got {record!r}")
        fields = (record["service"], record["request"], record["reply"])
        if not all(isinstance(field, str) for field in fields):
            raise ValueError(f"service, request and reply must be strings, got {record!r}")
        try:
            reply = base64.b64decode(record["reply"], validate=True)
        except ValueError as error:  # binascii.Error is one
            raise ValueError(f"reply is not base64: {error}") from None
        return cls(record["service"], record["request"], reply)


def _line(record: Mapping[str, Any]) -> bytes:
    return json.dumps(record, separators=(",", ":")).encode() + b"\n"


@dataclass(frozen=True)
class _Journal:
    """What a journal file holds."""

    header: dict[str, Any]
    entries: list[Entry]
    received: list[tuple[str, bytes]]
    """Requests taken, in order: (service, payload)."""
    published: int
    """Messages the simulator had published (the last count written)."""
    ended: bool
    complete: int
    """Bytes of complete lines."""


def _read(path: Path) -> _Journal | None:
    """What the journal at ``path`` holds; None if it is missing or empty. ``JournalError`` if
    a complete line is not a journal line."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    complete = data.rfind(b"\n") + 1  # a last line without its newline was cut by the kill
    lines = data[:complete].splitlines()
    if not lines:
        return None
    try:
        header = json.loads(lines[0])
    except ValueError as error:
        raise JournalError(f"{path}: line 1 is not a journal header: {error}") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise JournalError(f"{path}: not a {FORMAT} file (its first line is {lines[0][:80]!r})")
    nonce = header.get("nonce")
    if not isinstance(nonce, str) or not nonce:
        raise JournalError(f"{path}: the header has no nonce (request ids are made from it)")
    entries: list[Entry] = []
    received: list[tuple[str, bytes]] = []
    published, ended = 0, False
    for number, line in enumerate(lines[1:], start=2):
        try:
            record = json.loads(line)
            if isinstance(record, dict) and set(record) == {"published"}:
                count = record["published"]
                if isinstance(count, bool) or not isinstance(count, int) or count < published:
                    raise ValueError(f"a count of messages must grow, got {count!r}")
                published = count
            elif record == {"ended": True}:
                ended = True
            elif isinstance(record, dict) and set(record) == {"received", "payload"}:
                received.append(_received(record))
            else:
                entries.append(Entry.from_record(record))
        except ValueError as error:
            raise JournalError(f"{path}: line {number} is not a journal entry: {error}") from None
    return _Journal(header, entries, received, published, ended, complete)


def has_ended(path: Path, episode: Mapping[str, Any]) -> bool:
    """Whether ``path`` is the journal of ``episode`` (JSON) and that episode has ended: a
    simulator restarted after it kept its result has nothing left to play."""
    try:
        found = _read(path)
    except JournalError:
        return False
    wanted = json.loads(json.dumps(dict(episode)))
    return found is not None and found.ended and found.header.get("episode") == wanted


def _received(record: dict[str, Any]) -> tuple[str, bytes]:
    """A ``received`` line's (service, payload); ``ValueError`` if it is not one."""
    service, payload = record["received"], record["payload"]
    if not isinstance(service, str) or not isinstance(payload, str):
        raise ValueError(f"received and payload must be strings, got {record!r}")
    try:
        return service, base64.b64decode(payload, validate=True)
    except ValueError as error:
        raise ValueError(f"payload is not base64: {error}") from None


class JournalBus:
    """A :class:`~cobench.runtime.bus.Bus` that journals the answers to its calls and, on a
    journal with answers already, replays them first (see the module doc).

    One thread calls and publishes (the simulator's episode): replayed answers are handed
    out in the order the calls come.

    Args:
        bus: the node's bus (not closed by :meth:`close`).
        path: the journal file; created if missing.
        episode: what the journal is of (JSON): a journal of another episode, or of one that
            has ended (:meth:`end`), is refused with ``JournalError``.
    """

    def __init__(self, bus: Bus, path: Path, episode: Mapping[str, Any]) -> None:
        self.bus = bus
        self.path = path
        self.episode = json.loads(json.dumps(dict(episode)))
        found = _read(path)
        self._entries: list[Entry] = []
        """The journal's answers when it was opened, replayed in order."""
        self._received: list[tuple[str, bytes]] = []
        """The requests the journal had taken when it was opened."""
        self._next = 0
        """The entry the next replayed call takes."""
        self._published = 0
        if found is None:
            self.nonce = uuid.uuid4().hex
            header = {"format": FORMAT, "episode": self.episode, "nonce": self.nonce}
            path.write_bytes(_line(header))
        else:
            if found.header.get("episode") != self.episode:
                raise JournalError(
                    f"{path} is the journal of episode {found.header.get('episode')}, not of "
                    f"this one ({self.episode}): give a new journal path for a new episode"
                )
            if found.ended:
                raise JournalError(
                    f"{path} is the journal of an episode that has ended: give a new journal "
                    "path for a new episode"
                )
            self.nonce = str(found.header["nonce"])
            self._entries = found.entries
            self._received = found.received
            self._published = found.published
            os.truncate(path, found.complete)
        self.replayed = len(self._entries)
        """Calls the journal had answered when it was opened (0: a fresh start)."""
        self.taken = len(self._received)
        """Requests the journal had taken when it was opened."""
        self.to_suppress = self._published
        """Messages the dead simulator had published, not to be published again."""
        self.suppressed = 0
        """Messages not published because they were replayed."""
        self._lock = threading.Lock()
        self._file = path.open("ab")
        self._ids = itertools.count(1)

    @property
    def resumed(self) -> bool:
        """Whether the journal had answers or requests when opened: the episode is being
        resumed."""
        return self.replayed > 0 or self.taken > 0

    @property
    def replaying(self) -> bool:
        """Whether calls are still answered, or messages held back, from the journal."""
        with self._lock:
            return self._next < self.replayed or self.suppressed < self.to_suppress

    def answers(self, service: str) -> list[bytes]:
        """The journal's answers to ``service`` when it was opened, in order."""
        return [entry.reply for entry in self._entries if entry.service == service]

    def received(self, service: str) -> list[bytes]:
        """The requests to ``service`` the journal had taken when it was opened, in order."""
        return [payload for name, payload in self._received if name == service]

    def receive(self, service: str, payload: bytes) -> None:
        """Journal a request taken on ``service`` (before it is acted on: a new node acts on
        it again, from the same answers)."""
        record = {"received": service, "payload": base64.b64encode(payload).decode("ascii")}
        with self._lock:
            self._write(_line(record))

    def request_ids(self) -> Callable[[], str]:
        """Request ids for the task tree that are the same in a replay: ``<nonce>-<n>``, the
        nonce the journal's own (unique to this episode)."""
        return lambda: f"{self.nonce}-{next(self._ids)}"

    def publish(self, topic: str, payload: bytes, *, lossy: bool = False) -> None:
        """Publish, unless the dead simulator had published it already (replaying)."""
        with self._lock:
            if self.suppressed < self.to_suppress:
                self.suppressed += 1
                return
        self.bus.publish(topic, payload, lossy=lossy)
        with self._lock:  # counted once sent: a kill before the count sends it again, at most
            self._published += 1
            self._write(_line({"published": self._published}))

    def subscribe(self, topic: str, callback: Callable[[bytes], None]) -> Subscription:
        """The inner bus's subscription."""
        return self.bus.subscribe(topic, callback)

    def serve(self, service: str, handler: ServiceHandler) -> Subscription:
        """The inner bus's service."""
        return self.bus.serve(service, handler)

    def call(
        self,
        service: str,
        request: bytes,
        timeout: float = DEFAULT_TIMEOUT,
        *,
        accept: Accept | None = None,
    ) -> bytes:
        """The journal's answer while replaying (``JournalDivergenceError`` if this is not the
        call it answered), else the inner bus's answer (one ``accept`` took), journaled before
        it is returned."""
        return self.recall(
            service, request, lambda: self.bus.call(service, request, timeout, accept=accept)
        )

    def recall(self, service: str, request: bytes, fetch: Callable[[], bytes]) -> bytes:
        """Like :meth:`call`, for an answer that ``fetch`` gets some other way (an estimate
        that came on a topic): the journal's while replaying, else ``fetch()``'s, journaled."""
        digest = request_digest(request)
        with self._lock:
            if self._next < self.replayed:
                entry = self._entries[self._next]
                self._next += 1
                if (entry.service, entry.request) != (service, digest):
                    raise JournalDivergenceError(
                        f"replayed call {self._next} of {self.replayed} is {service} (request "
                        f"{digest}), but the journal answered {entry.service} (request "
                        f"{entry.request}) there: this node did not replay the same "
                        "episode"
                    )
                if self._next == self.replayed:
                    log.info("journal %s replayed (%d calls): live", self.path, self.replayed)
                return entry.reply
        reply = fetch()
        with self._lock:
            self._write(Entry(service, digest, reply).to_line())
        return reply

    def end(self) -> None:
        """Mark the episode ended: the journal is not replayed again (see ``episode``)."""
        with self._lock:
            self._write(_line({"ended": True}))

    def _write(self, line: bytes) -> None:
        self._file.write(line)
        self._file.flush()  # in the OS's hands: a kill -9 of this process keeps it

    def close(self) -> None:
        """Close the journal file (the inner bus stays open)."""
        with self._lock:
            self._file.close()
