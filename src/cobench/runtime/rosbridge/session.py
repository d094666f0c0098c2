"""One rosbridge client's outbox: bounded, thread-safe, O(1) per message, never blocking the bus.

The bus calls back from the publisher's thread (with ``InProcessBus``, the robot's control
loop itself), so handing a message to a client must cost a few microseconds whatever the
client does. Each client has two bounded queues:

- *visual* messages (hand, social force, decision, workbench, point cloud) in arrival order;
  when the queue (or a subscription's own ``queue_length``) is full the oldest is dropped and
  counted;
- *reliable* messages (task tree state and events, scenario events, and the gateway's own
  replies), never dropped: when this queue is full the client is too slow to follow the task,
  and it is disconnected instead (close code 1008, with the reason).

The sending side (the WebSocket server's event loop) is woken through ``wake`` only when the
outbox goes from empty to non-empty, so a burst costs one wake-up, not one per message.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import msgspec

from cobench.runtime.codec import MessageError
from cobench.runtime.rosbridge.messages import TopicSpec, to_ros

log = logging.getLogger(__name__)

POLICY_VIOLATION = 1008
"""WebSocket close code for a client disconnected for falling behind on reliable topics."""

STATUS_LEVELS = {"info": 0, "warning": 1, "error": 2, "none": 3}
"""rosbridge's status levels; a client gets those at or above its level (``error`` at first)."""

_encoder = msgspec.json.Encoder()
_warned_topics: set[tuple[str, str]] = set()

RequestId = str | int | None
"""A rosbridge ``id``: echoed in the answers to the request that carried it."""


def encode_message(message: dict[str, Any]) -> bytes:
    """One rosbridge message as JSON text bytes."""
    return _encoder.encode(message)


class Frame:
    """One bus message on its way to clients, shared by all of them.

    It is converted to its rosbridge ``publish`` message once, on first use, by the sending
    side: the bus callback that makes it does no parsing at all.
    """

    __slots__ = ("_encoded", "payload", "spec", "topic")

    def __init__(self, topic: str, spec: TopicSpec, payload: bytes) -> None:
        self.topic = topic
        self.spec = spec
        self.payload = payload
        self._encoded: dict[str, bytes | None] = {}

    def encoded(self, type: str | None = None) -> bytes | None:
        """``{"op": "publish", "topic", "msg"}`` as JSON with ``msg`` a ``type`` (default: the
        topic's own type), or None if the payload does not fit it. Each type is converted
        once, however many clients take it."""
        type = self.spec.type if type is None else type
        if type not in self._encoded:
            try:
                msg = to_ros(type, self.payload)
            except MessageError as error:
                if (self.topic, type) not in _warned_topics:
                    _warned_topics.add((self.topic, type))
                    log.warning("not bridging a message on %s as %s: %s", self.topic, type, error)
                self._encoded[type] = None
                return None
            message = {"op": "publish", "topic": self.topic, "msg": msg}
            self._encoded[type] = encode_message(message)
        return self._encoded[type]


class TopicSubscription:
    """A client's subscription to one concrete topic, merged over the ``id``s it used.

    As rosbridge does, several ``subscribe`` calls for one topic give one stream: the smallest
    ``throttle_rate`` and the largest ``queue_length`` of them apply.
    """

    __slots__ = ("ids", "last", "queue_length", "spec", "throttle", "topic", "type")

    def __init__(self, topic: str, spec: TopicSpec, type: str | None = None) -> None:
        self.topic = topic
        self.spec = spec
        self.type = spec.type if type is None else type
        """The type the client takes the topic as (one of ``spec.types``)."""
        self.ids: dict[RequestId, tuple[float, int]] = {}
        self.throttle = 0.0
        """Seconds at least between two messages (visual topics only)."""
        self.queue_length = 0
        """Most messages of this topic waiting for the client; 0: the client's whole queue."""
        self.last = float("-inf")

    def add(self, request_id: RequestId, throttle: float, queue_length: int) -> None:
        self.ids[request_id] = (throttle, queue_length)
        self._merge()

    def remove(self, request_id: RequestId) -> bool:
        """Drop one id's share; True when no id is left."""
        self.ids.pop(request_id, None)
        if self.ids:
            self._merge()
        return not self.ids

    def _merge(self) -> None:
        self.throttle = min(throttle for throttle, _ in self.ids.values())
        lengths = [length for _, length in self.ids.values()]
        self.queue_length = 0 if 0 in lengths else max(lengths)


@dataclass(frozen=True, slots=True)
class ClientStats:
    """What happened to one client's messages (for tests, logs and the UI).

    Attributes:
        client: the gateway's id for the client.
        peer: where it connected from.
        open: still connected.
        sent: messages handed to its connection.
        dropped: visual messages dropped because it fell behind (oldest first).
        disconnected: the gateway disconnected it for falling behind on a reliable topic.
        close_reason: why the gateway closed it ("" if it did not).
        pending: messages waiting in its queues.
        subscriptions: the topics it is subscribed to.
    """

    client: int
    peer: str
    open: bool
    sent: int
    dropped: int
    disconnected: bool
    close_reason: str
    pending: int
    subscriptions: tuple[str, ...]


class ClientSession:
    """One connected client: its subscriptions, advertisements and bounded outbox.

    Args:
        client_id: the gateway's id for it.
        peer: where it connected from (for logs).
        queue_size: most visual messages waiting; beyond, the oldest is dropped.
        reliable_queue_size: most reliable messages and replies waiting; beyond, the client is
            disconnected.
        wake: called (from any thread) when the outbox has something new or the client must be
            closed; must not block.
        max_pending_calls: service calls in flight at once.
        max_pending_publishes: publishes waiting for the bus at once.
    """

    def __init__(
        self,
        client_id: int,
        peer: str,
        *,
        queue_size: int,
        reliable_queue_size: int,
        wake: Callable[[], None],
        max_pending_calls: int = 16,
        max_pending_publishes: int = 64,
    ) -> None:
        if queue_size < 1 or reliable_queue_size < 1:
            raise ValueError(
                f"queue sizes must be at least 1, got {queue_size} and {reliable_queue_size}"
            )
        self.client_id = client_id
        self.peer = peer
        self.queue_size = queue_size
        self.reliable_queue_size = reliable_queue_size
        self.subscriptions: dict[str, TopicSubscription] = {}
        self.advertised: dict[str, set[RequestId]] = {}
        self.status_level = STATUS_LEVELS["error"]
        """Least severity of ``status`` messages it gets (rosbridge's ``set_level``)."""
        self.call_slots = threading.BoundedSemaphore(max_pending_calls)
        """One per service call in flight."""
        self.publish_slots = threading.BoundedSemaphore(max_pending_publishes)
        """One per client publish not yet on the bus."""
        self._wake = wake
        self._lock = threading.Lock()
        self._reliable: deque[Frame | bytes] = deque()
        self._visual: OrderedDict[int, Frame] = OrderedDict()
        self._by_topic: dict[str, deque[int]] = {}
        self._seq = 0
        self._signalled = False
        self._close: tuple[int, str] | None = None
        self._slow = False
        self._open = True
        self._sent = 0
        self._dropped = 0

    # -- the bus side (any thread) -----------------------------------------------------

    def push_visual(self, frame: Frame, queue_length: int = 0) -> None:
        """Queue a visual message, dropping this topic's or the client's oldest if full."""
        limit = self.queue_size if queue_length <= 0 else min(queue_length, self.queue_size)
        with self._lock:
            if not self._open or self._close is not None:
                return
            mine = self._by_topic.get(frame.topic)
            if mine is None:
                mine = self._by_topic[frame.topic] = deque()
            if len(mine) >= limit:
                del self._visual[mine.popleft()]
                self._dropped += 1
            elif len(self._visual) >= self.queue_size:
                _, oldest = self._visual.popitem(last=False)
                self._by_topic[oldest.topic].popleft()
                self._dropped += 1
            self._visual[self._seq] = frame
            mine.append(self._seq)
            self._seq += 1
            wake = not self._signalled
            self._signalled = True
        if wake:
            self._wake()

    def push_reliable(self, item: Frame | bytes) -> bool:
        """Queue a message that must not be lost; False (and the client is closed) if full."""
        with self._lock:
            if not self._open or self._close is not None:
                return False
            if len(self._reliable) >= self.reliable_queue_size:
                topic = item.topic if isinstance(item, Frame) else "its replies"
                self._close = (
                    POLICY_VIOLATION,
                    f"too slow: {self.reliable_queue_size} messages pending on reliable "
                    f"topics ({topic}); reconnect and resubscribe",
                )
                self._slow = True
                self._clear()
                accepted, wake = False, True
            else:
                self._reliable.append(item)
                accepted, wake = True, not self._signalled
                self._signalled = True
        if wake:
            self._wake()
        return accepted

    def request_close(self, code: int, reason: str) -> None:
        """Ask the connection side to close this client (``close_request``), e.g. on shutdown."""
        with self._lock:
            if self._close is not None or not self._open:
                return
            self._close = (code, reason)
            self._clear()
        self._wake()

    def _clear(self) -> None:
        self._reliable.clear()
        self._visual.clear()
        self._by_topic.clear()

    def send(self, message: dict[str, Any]) -> bool:
        """Queue one of the gateway's own messages (status, service_response): never dropped."""
        return self.push_reliable(encode_message(message))

    # -- the connection side -----------------------------------------------------------

    def pull(self, limit: int = 64) -> list[bytes]:
        """Up to ``limit`` messages to send now, reliable ones first, each oldest first."""
        items: list[Frame | bytes] = []
        with self._lock:
            while self._reliable and len(items) < limit:
                items.append(self._reliable.popleft())
            while self._visual and len(items) < limit:
                _, frame = self._visual.popitem(last=False)
                self._by_topic[frame.topic].popleft()
                items.append(frame)
            if not self._reliable and not self._visual:
                self._signalled = False
        out = [item if isinstance(item, bytes) else self._encode(item) for item in items]
        messages = [message for message in out if message is not None]
        with self._lock:
            self._sent += len(messages)
        return messages

    def _encode(self, frame: Frame) -> bytes | None:
        """``frame`` as the type this client takes its topic as (the topic's own type for a
        frame queued before the client unsubscribed, as it always was)."""
        sub = self.subscriptions.get(frame.topic)
        return frame.encoded(None if sub is None else sub.type)

    @property
    def close_request(self) -> tuple[int, str] | None:
        """``(code, reason)`` once the gateway wants this client disconnected."""
        return self._close

    @property
    def too_slow(self) -> bool:
        """It was disconnected for falling behind on a reliable topic."""
        return self._slow

    @property
    def is_open(self) -> bool:
        return self._open

    def mark_closed(self) -> None:
        """The connection is gone: queue nothing more."""
        with self._lock:
            self._open = False
            self._clear()

    def stats(self) -> ClientStats:
        with self._lock:
            return ClientStats(
                client=self.client_id,
                peer=self.peer,
                open=self._open,
                sent=self._sent,
                dropped=self._dropped,
                disconnected=self._slow,
                close_reason=self._close[1] if self._close is not None else "",
                pending=len(self._reliable) + len(self._visual),
                subscriptions=tuple(sorted(self.subscriptions.copy())),
            )
