"""A rosbridge v2 gateway onto the bus, so roslibjs and roslibpy clients work unchanged.

``RosbridgeGateway`` is the protocol (docs/web.md), independent of any web server: per-client
sessions, the ops ``subscribe``, ``unsubscribe``, ``advertise``, ``unadvertise``, ``publish``,
``call_service`` (answered by ``service_response``) and ``set_level``, and ``status`` messages
for every refused request (which changes nothing). ``RosbridgeServer`` / ``serve_rosbridge``
put it on a WebSocket at the root path, as rosbridge_server does::

    gateway = RosbridgeGateway(bus)
    with RosbridgeServer(gateway, port=9090) as server:   # ws://127.0.0.1:9090/
        ...
    gateway.close()

**Never blocks the robot.** The bus calls back from the publisher's thread (the control loop,
with ``InProcessBus``); the gateway's callback only puts the message in each subscribed
client's bounded queue, in O(1), without parsing it. Visual topics drop their oldest message
when a client falls behind; reliable ones (task tree state and events, scenario events) are
never dropped: that client is disconnected instead (close code 1008). Service calls and client
publishes go to the bus from worker threads, never from the server's event loop.

**Agents.** Given ``keys`` (agent id to agent key, ``cobench agent-key``), the gateway signs
every ``/task_tree/adjust`` call for those agents, for a manager that authenticates agents,
and refuses calls for any other agent without forwarding them: its web users may act as those
agents only.
"""

from __future__ import annotations

import functools
import itertools
import logging
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import msgspec

from cobench.runtime.auth import check_key
from cobench.runtime.bus import DEFAULT_TIMEOUT, Bus, Subscription
from cobench.runtime.codec import MAX_DEPTH, MAX_MESSAGE_BYTES, MessageError, decode, encode
from cobench.runtime.names import check_name
from cobench.runtime.rosbridge.messages import (
    CLIENT_TOPICS,
    DEFAULT_TOPICS,
    POINT_STAMPED,
    STRING,
    TopicSpec,
    canonical_type,
    find_topic,
    from_ros,
)
from cobench.runtime.rosbridge.server import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    RosbridgeServer,
    serve_rosbridge,
)
from cobench.runtime.rosbridge.session import (
    STATUS_LEVELS,
    ClientSession,
    ClientStats,
    Frame,
    RequestId,
    TopicSubscription,
)
from cobench.runtime.tasktree.client import sign_request
from cobench.runtime.tasktree.manager import ADJUST
from cobench.runtime.tasktree.messages import AdjustRequest
from cobench.validation import shown

__all__ = [
    "CLIENT_TOPICS",
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "DEFAULT_QUEUE_SIZE",
    "DEFAULT_SERVICES",
    "DEFAULT_TOPICS",
    "POINT_STAMPED",
    "STRING",
    "ClientSession",
    "ClientStats",
    "RosbridgeGateway",
    "RosbridgeServer",
    "TopicSpec",
    "serve_rosbridge",
]

log = logging.getLogger(__name__)

DEFAULT_SERVICES = ("/task_tree/adjust", "/task_tree/get")
"""Services clients may call: the task tree manager's (docs/runtime.md)."""

DEFAULT_QUEUE_SIZE = 256
"""Messages waiting per client before visual ones are dropped (or a reliable one disconnects)."""

OPS = (
    "advertise",
    "call_service",
    "publish",
    "set_level",
    "subscribe",
    "unadvertise",
    "unsubscribe",
)
"""The rosbridge v2 operations a client may send."""

_HISTORY = 256  # closed clients whose stats are kept
_MAX_IDS = 64  # ids one client may use for one topic
GOING_AWAY = 1001


class _Refused(Exception):
    """A client message that cannot be carried out: its text says what and what is expected,
    on one line (a line break quoted from the client, say in a key named in a schema error,
    is written ``\\n``)."""

    def __init__(self, message: str, *, level: str = "error") -> None:
        super().__init__(message.replace("\r", "\\r").replace("\n", "\\n"))
        self.level = level


class RosbridgeGateway:
    """The rosbridge v2 protocol between WebSocket clients and a bus.

    Args:
        bus: where the topics and services are.
        topics: the topics clients may subscribe to (the topic table of docs/web.md).
        client_topics: the topics clients may advertise and publish to.
        services: the services clients may call.
        queue_size: per client, most visual messages waiting before the oldest is dropped.
        reliable_queue_size: per client, most reliable messages (and replies) waiting before
            the client is disconnected; ``queue_size`` when None.
        service_timeout: seconds a service call waits for its answer.
        service_workers: threads making service calls (each call blocks one until answered).
        max_pending_calls: per client, service calls in flight; more are refused.
        max_pending_publishes: per client, publishes not yet on the bus; more are dropped.
        max_subscriptions: per client, topics subscribed at once.
        max_message_bytes: the largest message a client may send.
        keys: agent id to agent key: the agents clients may act as on ``/task_tree/adjust``,
            whose calls are signed; None: calls are forwarded as they are.
        clock: wall-clock seconds, stamped on signed calls.
        on_disconnect: called with the topics a client had advertised when it goes (from
            the server's thread: it must not block), so that a node whose commands came from
            that client can hold what it drives, as a driver stops an arm whose commander is
            gone.
    """

    def __init__(
        self,
        bus: Bus,
        *,
        topics: Iterable[TopicSpec] = DEFAULT_TOPICS,
        client_topics: Iterable[TopicSpec] = CLIENT_TOPICS,
        services: Iterable[str] = DEFAULT_SERVICES,
        queue_size: int = DEFAULT_QUEUE_SIZE,
        reliable_queue_size: int | None = None,
        service_timeout: float = DEFAULT_TIMEOUT,
        service_workers: int = 4,
        max_pending_calls: int = 16,
        max_pending_publishes: int = 64,
        max_subscriptions: int = 64,
        max_message_bytes: int = MAX_MESSAGE_BYTES,
        keys: Mapping[str, str] | None = None,
        clock: Callable[[], float] = time.time,
        on_disconnect: Callable[[frozenset[str]], None] | None = None,
    ) -> None:
        self.bus = bus
        self._on_disconnect = on_disconnect
        self._keys = (
            None if keys is None else {agent: check_key(key, agent) for agent, key in keys.items()}
        )
        self.clock = clock
        self.topics = tuple(topics)
        self.client_topics = tuple(client_topics)
        self.services = tuple(check_name(service) for service in services)
        self.queue_size = queue_size
        self.reliable_queue_size = (
            queue_size if reliable_queue_size is None else reliable_queue_size
        )
        if self.queue_size < 1 or self.reliable_queue_size < 1:
            raise ValueError(
                f"queue sizes must be at least 1, got {queue_size} and {reliable_queue_size}"
            )
        if service_timeout <= 0 or service_workers < 1:
            raise ValueError(
                "service_timeout must be > 0 s and service_workers at least 1, got "
                f"{service_timeout} and {service_workers}"
            )
        self.service_timeout = service_timeout
        self.max_pending_calls = max_pending_calls
        self.max_pending_publishes = max_pending_publishes
        self.max_subscriptions = max_subscriptions
        self.max_message_bytes = max_message_bytes
        self._ops: dict[str, Callable[[ClientSession, dict[str, Any], RequestId], None]] = {
            "advertise": self._advertise,
            "call_service": self._call_service,
            "publish": self._publish,
            "set_level": self._set_level,
            "subscribe": self._subscribe,
            "unadvertise": self._unadvertise,
            "unsubscribe": self._unsubscribe,
        }
        self._lock = threading.Lock()  # routes, latest, sessions; taken briefly by callbacks
        self._bus_lock = threading.Lock()  # bus (un)subscriptions; never taken by callbacks
        self._routes: dict[str, tuple[tuple[ClientSession, TopicSubscription], ...]] = {}
        self._latest: dict[str, Frame] = {}
        self._bus_subscriptions: dict[str, Subscription] = {}
        self._sessions: dict[int, ClientSession] = {}
        self._history: deque[ClientSession] = deque(maxlen=_HISTORY)
        self._ids = itertools.count(1)
        self._slow_disconnects = 0
        self._closed = False
        self._calls = ThreadPoolExecutor(service_workers, thread_name_prefix="rosbridge-call")
        self._publisher = ThreadPoolExecutor(1, thread_name_prefix="rosbridge-publish")
        with self._bus_lock:
            for spec in self.topics:
                if spec.latched:  # keep the last message even before anyone subscribes
                    self._bus_subscriptions[spec.name] = self.bus.subscribe(
                        spec.name, functools.partial(self._deliver, spec.name, spec)
                    )

    # -- clients ------------------------------------------------------------------------

    def connect(self, wake: Callable[[], None], *, peer: str = "") -> ClientSession:
        """A new client; ``wake()`` is called (from any thread) when it has messages to send."""
        with self._lock:
            if self._closed:
                raise RuntimeError("the rosbridge gateway is closed")
            session = ClientSession(
                next(self._ids),
                peer,
                queue_size=self.queue_size,
                reliable_queue_size=self.reliable_queue_size,
                wake=wake,
                max_pending_calls=self.max_pending_calls,
                max_pending_publishes=self.max_pending_publishes,
            )
            self._sessions[session.client_id] = session
        log.info("rosbridge client %d connected from %s", session.client_id, peer or "?")
        return session

    def disconnect(self, session: ClientSession) -> None:
        """The client is gone: drop its subscriptions and advertisements."""
        for topic in list(session.subscriptions):
            self._drop_subscription(session, topic)
        advertised = frozenset(session.advertised)
        session.advertised.clear()
        if advertised and self._on_disconnect is not None:
            try:
                self._on_disconnect(advertised)
            except Exception:
                log.exception(
                    "the disconnect handler failed for rosbridge client %d", session.client_id
                )
        session.mark_closed()
        with self._lock:
            if self._sessions.pop(session.client_id, None) is None:
                return
            self._history.append(session)
            if session.too_slow:
                self._slow_disconnects += 1
        stats = session.stats()
        if session.too_slow:
            log.warning(
                "rosbridge client %d (%s) disconnected: %s",
                stats.client,
                stats.peer,
                stats.close_reason,
            )
        else:
            log.info("rosbridge client %d disconnected", session.client_id)

    def client_stats(self) -> list[ClientStats]:
        """Every connected client's counters, and those of recently closed ones, oldest first."""
        with self._lock:
            sessions = [*self._history, *self._sessions.values()]
        return sorted((session.stats() for session in sessions), key=lambda s: s.client)

    @property
    def closed(self) -> bool:
        """``close()`` was called: no more clients."""
        return self._closed

    @property
    def slow_disconnects(self) -> int:
        """Clients disconnected so far for falling behind on a reliable topic."""
        with self._lock:
            return self._slow_disconnects

    def close(self) -> None:
        """Stop bridging: release the bus subscriptions and the worker threads."""
        with self._lock:
            self._closed = True
            sessions = list(self._sessions.values())
        for session in sessions:
            session.request_close(GOING_AWAY, "the rosbridge gateway is closing")
            self.disconnect(session)
        with self._bus_lock:
            subscriptions = list(self._bus_subscriptions.values())
            self._bus_subscriptions.clear()
        for subscription in subscriptions:
            try:
                subscription.close()
            except Exception:
                log.exception("could not close a bus subscription")
        self._calls.shutdown(wait=True, cancel_futures=True)
        self._publisher.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> RosbridgeGateway:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- messages from a client ---------------------------------------------------------

    def receive(self, session: ClientSession, data: str | bytes) -> None:
        """Handle one message from ``session``: a rosbridge JSON text.

        Answers (``status``, ``service_response``) and topic messages go to the session's
        outbox; a bad message gets an error ``status`` and changes nothing.
        """
        if not session.is_open:
            return
        request_id: RequestId = None
        try:
            if not isinstance(data, str):
                raise _Refused(
                    "binary WebSocket frames are not supported: send rosbridge JSON as text"
                )
            try:
                text = data.encode("utf-8")
            except UnicodeEncodeError as error:  # a lone surrogate: no WebSocket text has one
                raise _Refused(f"the message is not valid UTF-8 text: {error.reason}") from None
            try:
                message = decode(text, max_bytes=self.max_message_bytes, max_depth=MAX_DEPTH)
            except MessageError as error:
                raise _Refused(
                    f"{error}; expected a JSON object such as "
                    '{"op": "subscribe", "topic": "/task_tree/state"}'
                ) from None
            if not isinstance(message, dict):
                raise _Refused(f"expected a JSON object with an 'op', got {type(message).__name__}")
            raw_id = message.get("id")
            if raw_id is not None and (
                not isinstance(raw_id, str | int) or isinstance(raw_id, bool)
            ):
                raise _Refused(f"'id' must be a string or an integer, got {shown(raw_id)}")
            request_id = raw_id
            op = message.get("op")
            handler = self._ops.get(op) if isinstance(op, str) else None
            if handler is None:
                what = "has no 'op'" if op is None else f"has an unknown op {shown(op)}"
                raise _Refused(f"the message {what}; expected one of {', '.join(OPS)}")
            handler(session, message, request_id)
        except _Refused as refusal:
            self._status(session, refusal.level, str(refusal), request_id)
        except Exception as error:  # a message we did not foresee: say so, keep the connection
            log.exception("rosbridge: could not handle a message from %s", session.peer)
            self._status(
                session, "error", f"the message could not be handled: {_line(error)}", request_id
            )

    def _status(self, session: ClientSession, level: str, text: str, request_id: RequestId) -> None:
        if STATUS_LEVELS[level] < session.status_level:
            return
        status: dict[str, Any] = {"op": "status", "level": level, "msg": text}
        if request_id is not None:
            status["id"] = request_id
        session.send(status)

    # -- subscribe / unsubscribe ----------------------------------------------------------

    def _subscribe(self, session: ClientSession, message: dict[str, Any], rid: RequestId) -> None:
        topic = _text(message, "topic", "subscribe", "a topic name such as '/task_tree/state'")
        spec = self._bridged(topic, "subscribe")
        wanted = _subscription_type(message, spec, topic)
        throttle_ms = _count(message, "throttle_rate", "subscribe", "milliseconds")
        queue_length = _count(message, "queue_length", "subscribe", "messages")
        compression = message.get("compression")
        if compression not in (None, "none"):
            raise _Refused(
                f"subscribe: compression {shown(compression)} is not supported; use 'none' "
                "(messages are JSON text)"
            )
        sub = session.subscriptions.get(topic)
        if sub is not None:
            if wanted != sub.type:
                raise _Refused(
                    f"subscribe: already subscribed to {topic} as {sub.type}; unsubscribe "
                    f"first to take it as {wanted}"
                )
            if rid not in sub.ids and len(sub.ids) >= _MAX_IDS:
                raise _Refused(
                    f"subscribe: {_MAX_IDS} subscriptions to {topic} already; reuse an id"
                )
            sub.add(rid, throttle_ms / 1000.0, queue_length)
            return
        if len(session.subscriptions) >= self.max_subscriptions:
            raise _Refused(
                f"subscribe: already subscribed to {self.max_subscriptions} topics, the most a "
                "client may hold; unsubscribe from one first"
            )
        sub = TopicSubscription(topic, spec, wanted)
        sub.add(rid, throttle_ms / 1000.0, queue_length)
        try:
            self._add_route(session, sub)
        except Exception as error:  # the bus refused (closed, or a bad name for it)
            raise _Refused(
                f"subscribe: could not subscribe to {topic} on the bus: {error}"
            ) from None
        session.subscriptions[topic] = sub

    def _unsubscribe(self, session: ClientSession, message: dict[str, Any], rid: RequestId) -> None:
        topic = _text(message, "topic", "unsubscribe", "the topic subscribed to")
        sub = session.subscriptions.get(topic)
        if sub is None:
            raise _Refused(f"unsubscribe: not subscribed to {shown(topic)}", level="warning")
        if rid is None:
            self._drop_subscription(session, topic)
        elif rid not in sub.ids:
            raise _Refused(
                f"unsubscribe: no subscription to {topic} has id {shown(rid)}", level="warning"
            )
        elif sub.remove(rid):
            self._drop_subscription(session, topic)

    def _bridged(self, topic: str, op: str) -> TopicSpec:
        _check_name(topic, op)
        spec = find_topic(self.topics, topic)
        if spec is None:
            known = ", ".join(spec.label for spec in self.topics)
            raise _Refused(f"{op}: unknown topic {shown(topic)}; the topics bridged are {known}")
        return spec

    def _add_route(self, session: ClientSession, sub: TopicSubscription) -> None:
        topic, spec = sub.topic, sub.spec
        with self._bus_lock:
            if topic not in self._bus_subscriptions:
                self._bus_subscriptions[topic] = self.bus.subscribe(
                    topic, functools.partial(self._deliver, topic, spec)
                )
            with self._lock:
                self._routes[topic] = (*self._routes.get(topic, ()), (session, sub))
                latest = self._latest.get(topic)
                if latest is not None:  # a latched topic: the last message first
                    session.push_reliable(latest)

    def _drop_subscription(self, session: ClientSession, topic: str) -> None:
        sub = session.subscriptions.pop(topic, None)
        if sub is None:
            return
        unused: Subscription | None = None
        with self._bus_lock:
            with self._lock:
                routes = tuple(r for r in self._routes.get(topic, ()) if r[0] is not session)
                if routes:
                    self._routes[topic] = routes
                else:
                    self._routes.pop(topic, None)
            if not routes and not sub.spec.latched:
                unused = self._bus_subscriptions.pop(topic, None)
            if unused is not None:
                unused.close()

    # -- the bus side (the publisher's thread) ------------------------------------------

    def _deliver(self, topic: str, spec: TopicSpec, payload: bytes) -> None:
        """Hand one bus message to every subscribed client: O(1) each, never blocking."""
        frame = Frame(topic, spec, payload)
        if spec.latched:
            with self._lock:
                self._latest[topic] = frame
                routes = self._routes.get(topic, ())
        else:
            routes = self._routes.get(topic, ())
        if spec.reliable:
            for session, _ in routes:
                session.push_reliable(frame)
            return
        now = 0.0
        for session, sub in routes:
            if sub.throttle > 0.0:
                now = now or time.monotonic()
                if now - sub.last < sub.throttle:
                    continue
                sub.last = now
            session.push_visual(frame, sub.queue_length)

    # -- advertise / unadvertise / publish ----------------------------------------------

    def _client_topic(self, topic: str, op: str) -> TopicSpec:
        _check_name(topic, op)
        spec = find_topic(self.client_topics, topic)
        if spec is None:
            allowed = ", ".join(spec.label for spec in self.client_topics) or "none"
            raise _Refused(
                f"{op}: clients may not publish to {shown(topic)}; the topics open to clients are "
                f"{allowed}"
            )
        return spec

    def _advertise(self, session: ClientSession, message: dict[str, Any], rid: RequestId) -> None:
        topic = _text(message, "topic", "advertise", "a topic name such as '/hand/command'")
        spec = self._client_topic(topic, "advertise")
        _check_type(message, spec, topic)
        ids = session.advertised.setdefault(topic, set())
        if rid not in ids and len(ids) >= _MAX_IDS:
            raise _Refused(f"advertise: {_MAX_IDS} advertisements of {topic} already; reuse an id")
        ids.add(rid)

    def _unadvertise(self, session: ClientSession, message: dict[str, Any], rid: RequestId) -> None:
        topic = _text(message, "topic", "unadvertise", "the topic advertised")
        ids = session.advertised.get(topic)
        if ids is None:
            raise _Refused(f"unadvertise: {shown(topic)} is not advertised", level="warning")
        ids.discard(rid)
        if rid is None or not ids:
            del session.advertised[topic]

    def _publish(self, session: ClientSession, message: dict[str, Any], rid: RequestId) -> None:
        topic = _text(message, "topic", "publish", "a topic name such as '/hand/command'")
        spec = self._client_topic(topic, "publish")
        if "msg" not in message:
            raise _Refused(f"publish to {topic} needs 'msg': a {spec.type}")
        try:
            payload = from_ros(spec.type, message["msg"])
        except MessageError as error:
            raise _Refused(f"publish to {topic}: {error}") from None
        # A reliable topic's message (an emergency stop) is never dropped for the limit, and
        # takes no slot: a client flooding the hand's topic cannot crowd out its stop.
        counted = not spec.reliable
        if counted and not session.publish_slots.acquire(blocking=False):
            raise _Refused(
                f"publish to {topic}: dropped, {self.max_pending_publishes} publishes are still "
                "waiting for the bus",
                level="warning",
            )

        def publish() -> None:
            try:
                self.bus.publish(topic, payload, lossy=not spec.reliable)
            except Exception as error:
                log.warning("could not publish a client's message on %s: %s", topic, error)
                self._status(session, "error", f"publish to {topic} failed: {error}", rid)
            finally:
                if counted:
                    session.publish_slots.release()

        try:
            self._publisher.submit(publish)
        except RuntimeError:  # shut down
            if counted:
                session.publish_slots.release()
            raise _Refused(f"publish to {topic}: the gateway is closing") from None

    # -- services -----------------------------------------------------------------------

    def _call_service(
        self, session: ClientSession, message: dict[str, Any], rid: RequestId
    ) -> None:
        service = _text(
            message, "service", "call_service", "a service name such as '/task_tree/adjust'"
        )
        try:
            if service not in self.services:
                raise _Refused(
                    f"call_service: unknown service {shown(service)}; the services open to "
                    f"clients are {', '.join(self.services) or 'none'}"
                )
            args = message.get("args")
            args = {} if args is None else args
            if not isinstance(args, dict):
                raise _Refused(
                    f"call_service {service}: 'args' must be a JSON object (the request), "
                    f"got {type(args).__name__}"
                )
            if self._keys is not None and service == ADJUST:
                args = self._signed(args, self._keys)
            if not session.call_slots.acquire(blocking=False):
                raise _Refused(
                    f"call_service {service}: {self.max_pending_calls} calls of this client are "
                    "still pending; wait for their answers"
                )
            try:
                self._calls.submit(self._call, session, service, encode(args), rid)
            except RuntimeError:
                session.call_slots.release()
                raise _Refused(f"call_service {service}: the gateway is closing") from None
        except _Refused as refusal:  # rosbridge answers the call too, so no client waits for it
            session.send(_service_response(service, str(refusal), False, rid))
            raise

    def _signed(self, args: dict[str, Any], keys: dict[str, str]) -> dict[str, Any]:
        """An adjust request signed for its agent; refused if clients may not act as it."""
        agent = args.get("agent")
        key = keys.get(agent) if isinstance(agent, str) else None
        if key is None:
            allowed = ", ".join(repr(a) for a in sorted(keys)) or "none"
            raise _Refused(
                f"call_service {ADJUST}: clients of this gateway may not act as agent "
                f"{shown(agent)}; the agents they may act as are {allowed}"
            )
        try:
            request = msgspec.convert({**args, "issued": None, "mac": None}, AdjustRequest)
        except msgspec.ValidationError:
            return args  # malformed: the manager refuses it, saying what is wrong
        if request.request_id is None:
            request = msgspec.structs.replace(request, request_id=uuid.uuid4().hex)
        signed: dict[str, Any] = msgspec.to_builtins(
            sign_request(request, key, issued=self.clock())
        )
        return signed

    def _call(self, session: ClientSession, service: str, request: bytes, rid: RequestId) -> None:
        """One service call, in a worker thread; its answer goes to the client's outbox."""
        try:
            values: Any = decode(self.bus.call(service, request, self.service_timeout))
            if isinstance(values, dict):
                response = _service_response(service, values, True, rid)
            else:
                response = _service_response(
                    service, f"service {service} answered with a non-object: {values!r}", False, rid
                )
        except Exception as error:  # unavailable, timed out, failed, or a garbled answer
            log.info("service call to %s failed: %s", service, error)
            response = _service_response(service, f"service {service} failed: {error}", False, rid)
        finally:
            session.call_slots.release()
        session.send(response)

    # -- misc ----------------------------------------------------------------------------

    def _set_level(self, session: ClientSession, message: dict[str, Any], rid: RequestId) -> None:
        level = message.get("level")
        if not isinstance(level, str) or level not in STATUS_LEVELS:  # a list is unhashable
            raise _Refused(
                f"set_level: 'level' must be one of {', '.join(STATUS_LEVELS)}, got {shown(level)}"
            )
        session.status_level = STATUS_LEVELS[level]


def _service_response(service: str, values: Any, result: bool, rid: RequestId) -> dict[str, Any]:
    response: dict[str, Any] = {
        "op": "service_response",
        "service": service,
        "values": values,
        "result": result,
    }
    if rid is not None:
        response["id"] = rid
    return response


def _text(message: dict[str, Any], field: str, op: str, expected: str) -> str:
    value = message.get(field)
    if not isinstance(value, str) or not value:
        got = "nothing" if value is None else shown(value)
        raise _Refused(f"{op} needs '{field}': {expected}, got {got}")
    return value


MAX_COUNT = 2**31 - 1
"""The largest ``throttle_rate`` or ``queue_length`` a client may ask for."""


def _count(message: dict[str, Any], field: str, op: str, unit: str) -> int:
    value = message.get(field)
    if value is None:
        return 0
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= MAX_COUNT:
        raise _Refused(
            f"{op}: '{field}' must be a whole number of {unit} in [0, {MAX_COUNT}], got "
            f"{shown(value)}"
        )
    return value


def _subscription_type(message: dict[str, Any], spec: TopicSpec, topic: str) -> str:
    """The type a ``subscribe`` takes ``topic`` as: its ``type`` if given (the topic's own or
    one of its ``also``), else the topic's own."""
    given = message.get("type")
    if given is None or given == "":
        return spec.type
    wanted = spec.type_for(given) if isinstance(given, str) else None
    if wanted is None:
        kinds = " or ".join(spec.types)
        raise _Refused(f"topic {topic} carries {kinds}, not {shown(given)}")
    return wanted


def _check_type(message: dict[str, Any], spec: TopicSpec, topic: str) -> None:
    given = message.get("type")
    if given is None or given == "":
        raise _Refused(f"{message.get('op')} {topic} needs 'type': {spec.type}")
    if not isinstance(given, str) or canonical_type(given) != canonical_type(spec.type):
        raise _Refused(f"topic {topic} carries {spec.type}, not {shown(given)}")


def _line(error: BaseException) -> str:
    """An exception's text on one line (a status is one line)."""
    return " ".join(str(error).split()) or type(error).__name__


def _check_name(name: str, op: str) -> None:
    """Refuse a name that is not a topic name, a trailing newline included (which the
    ``$``-anchored pattern of ``check_name`` lets through)."""
    try:
        check_name(name)
        ok = name == name.rstrip()
    except ValueError:
        ok = False
    if not ok:
        raise _Refused(
            f"{op}: topic names look like '/task_tree/state' (slash-separated words of letters, "
            f"digits and '_', each not starting with a digit), got {shown(name)}"
        )
