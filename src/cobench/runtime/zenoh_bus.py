"""The bus over Zenoh (eclipse-zenoh): nodes in separate processes or on separate machines.

Peer mode with explicit endpoints: a session listens only where told (loopback by default,
nothing at all for a pure client) and connects only where told; multicast scouting is off
unless asked for. Topics map to key expressions (``/task_tree/state`` → ``task_tree/state``);
services are queryables. Reliable streams publish with blocking congestion control, so a slow
subscriber slows the publisher rather than losing messages; lossy streams drop instead.

With a token, Zenoh's user/password authentication runs on every connection: a peer without
the same token cannot connect at all.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from cobench.runtime.bus import (
    DEFAULT_TIMEOUT,
    Accept,
    BusClosedError,
    ServiceError,
    ServiceHandler,
    ServiceUnavailableError,
    Subscription,
    UnacceptedReplyError,
)
from cobench.runtime.endpoints import parse_endpoint, require_token_beyond_loopback
from cobench.runtime.names import zenoh_key

log = logging.getLogger(__name__)

_SERVER_ERROR = b"cobench-server-error:"
"""Marks an error reply sent by a cobench server, as opposed to one made by Zenoh itself."""

TOKEN_USER = "cobench"
"""The user name under which the token is presented (the token is the password)."""


def _zenoh() -> Any:
    try:
        import zenoh
    except ImportError as error:  # pragma: no cover - a declared dependency
        raise ImportError(
            "the Zenoh bus needs eclipse-zenoh: pip install 'eclipse-zenoh>=1.2'"
        ) from error
    return zenoh


@dataclass(frozen=True, slots=True)
class ZenohOptions:
    """Where a Zenoh session listens and connects.

    Attributes:
        listen: endpoints to accept connections on, e.g. ``("tcp/127.0.0.1:7447",)``.
        connect: endpoints of peers to connect to; opening fails if none can be reached.
        token: shared secret; required to listen beyond loopback, checked on every link.
        multicast_scouting: discover peers on the LAN by multicast (off: explicit only).
        connect_timeout: seconds to wait for the ``connect`` endpoints when opening.
    """

    listen: Sequence[str] = ()
    connect: Sequence[str] = ()
    token: str | None = None
    multicast_scouting: bool = False
    connect_timeout: float = 5.0

    def __post_init__(self) -> None:
        for endpoint in (*self.listen, *self.connect):
            parse_endpoint(endpoint)
        require_token_beyond_loopback(self.listen, self.token)
        if not self.connect_timeout > 0:
            raise ValueError(f"connect_timeout must be > 0 s, got {self.connect_timeout!r}")


class _ZenohRegistration:
    def __init__(self, entity: Any) -> None:
        self._entity: Any = entity

    def close(self) -> None:
        if self._entity is not None:
            try:
                self._entity.undeclare()
            except Exception:  # the session may already be closed
                log.debug("undeclare failed", exc_info=True)
            self._entity = None


_RETRY_PAUSE = 0.02
"""Seconds between asks of a service nobody answered yet."""


class ZenohBus:
    """``Bus`` over one Zenoh session."""

    def __init__(self, options: ZenohOptions = ZenohOptions()) -> None:
        zenoh = _zenoh()
        self.options = options
        self._zenoh = zenoh
        self._lock = threading.Lock()
        self._publishers: dict[tuple[str, bool], Any] = {}
        self._closed = False
        config, dictionary = self._config(options)
        try:
            self._session = zenoh.open(config)
        except zenoh.ZError as error:
            targets = ", ".join(options.connect) or ", ".join(options.listen)
            raise ConnectionError(
                f"could not open the Zenoh session ({targets}): {error}. Is the peer running "
                "at that endpoint, and do both sides use the same --token?"
            ) from None
        finally:
            if dictionary is not None:
                os.unlink(dictionary)

    @staticmethod
    def _config(options: ZenohOptions) -> tuple[Any, str | None]:
        zenoh = _zenoh()
        config = zenoh.Config()
        config.insert_json5("mode", json.dumps("peer"))
        config.insert_json5("scouting/multicast/enabled", json.dumps(options.multicast_scouting))
        config.insert_json5("listen/endpoints", json.dumps(list(options.listen)))
        config.insert_json5("connect/endpoints", json.dumps(list(options.connect)))
        if options.listen:
            # Of two listening peers that learn of each other at once (both told by the seed
            # they joined through), only the one with the greater id dials. With Zenoh's
            # default, both dial, and the two crossing links can close each other with no
            # new attempt, leaving that pair unlinked for good. A session that does not
            # listen cannot be dialled, so it keeps dialling every peer it learns of.
            # (Gossip only: multicast scouting, when asked for, keeps Zenoh's default, since
            # with greater-zid there a link can wait for the next scout round.)
            strategy = json.dumps({"peer": {"to_router": "always", "to_peer": "greater-zid"}})
            config.insert_json5("scouting/gossip/autoconnect_strategy", strategy)
        if options.connect:
            config.insert_json5("connect/exit_on_failure", "true")
            config.insert_json5("connect/timeout_ms", str(int(options.connect_timeout * 1000)))
        dictionary = None
        if options.token is not None:
            auth: dict[str, str] = {"user": TOKEN_USER, "password": options.token}
            if options.listen:
                fd, dictionary = tempfile.mkstemp(prefix="cobench-auth-", suffix=".txt")
                with os.fdopen(fd, "w") as handle:
                    handle.write(f"{TOKEN_USER}:{options.token}\n")
                auth["dictionary_file"] = dictionary
            config.insert_json5("transport/auth/usrpwd", json.dumps(auth))
        return config, dictionary

    def publish(self, topic: str, payload: bytes, *, lossy: bool = False) -> None:
        publisher = self._publisher(topic, lossy)
        publisher.put(payload)

    def _publisher(self, topic: str, lossy: bool) -> Any:
        key = zenoh_key(topic)
        with self._lock:
            self._check_open()
            publisher = self._publishers.get((key, lossy))
            if publisher is None:
                congestion = self._zenoh.CongestionControl
                publisher = self._session.declare_publisher(
                    key,
                    congestion_control=congestion.DROP if lossy else congestion.BLOCK,
                )
                self._publishers[(key, lossy)] = publisher
            return publisher

    def subscribe(self, topic: str, callback: Callable[[bytes], None]) -> Subscription:
        key = zenoh_key(topic)

        def deliver(sample: Any) -> None:
            try:
                callback(sample.payload.to_bytes())
            except Exception:
                log.exception("subscriber of %s raised", topic)

        with self._lock:
            self._check_open()
            return _ZenohRegistration(self._session.declare_subscriber(key, deliver))

    def serve(self, service: str, handler: ServiceHandler) -> Subscription:
        key = zenoh_key(service)

        def answer(query: Any) -> None:
            request = query.payload.to_bytes() if query.payload is not None else b""
            replied = threading.Lock()

            def reply(payload: bytes) -> None:
                if not replied.acquire(blocking=False):
                    raise RuntimeError("a service request was answered twice")
                try:
                    query.reply(query.key_expr, payload)
                finally:
                    query.drop()

            try:
                handler(request, reply)
            except Exception as error:
                log.exception("server of %s raised", service)
                if replied.acquire(blocking=False):
                    query.reply_err(_SERVER_ERROR + f"server of {service} failed: {error}".encode())
                    query.drop()

        with self._lock:
            self._check_open()
            return _ZenohRegistration(self._session.declare_queryable(key, answer, complete=True))

    def call(
        self,
        service: str,
        request: bytes,
        timeout: float = DEFAULT_TIMEOUT,
        *,
        accept: Accept | None = None,
    ) -> bytes:
        key = zenoh_key(service)
        deadline = time.monotonic() + timeout
        refused: list[str] = []
        # With ``accept``, every server is asked and each answer heard (Zenoh's default
        # asks the best-matching one and keeps one answer per key).
        every = (
            {}
            if accept is None
            else {
                "target": self._zenoh.QueryTarget.ALL,
                "consolidation": self._zenoh.ConsolidationMode.NONE,
            }
        )
        while True:
            with self._lock:
                self._check_open()
            left = max(deadline - time.monotonic(), 0.001)
            replies = self._session.get(key, payload=request, timeout=left, **every)
            answered = False
            for reply in replies:
                answered = True
                if reply.ok is not None:
                    payload = bytes(reply.ok.payload.to_bytes())
                    why = None if accept is None else accept(payload)
                    if why is None:
                        return payload
                    refused.append(why)
                    log.warning("refused an answer of %s: %s", service, why)
                    continue
                error = bytes(reply.err.payload.to_bytes())
                if accept is not None:  # an error is no answer of the trusted server's
                    refused.append(f"an error reply: {error[:200].decode(errors='replace')}")
                    log.warning("refused an error reply of %s", service)
                    continue
                if not error.startswith(_SERVER_ERROR):  # Zenoh's own (a timeout)
                    break
                raise ServiceError(error[len(_SERVER_ERROR) :].decode(errors="replace"))
            # No reply at all: no queryable matched, so nothing reached a server (a peer
            # joining through another is routed a few milliseconds after it opens); ask
            # again until the timeout. A server that got the request answers or times out.
            if answered or time.monotonic() + _RETRY_PAUSE >= deadline:
                break
            time.sleep(_RETRY_PAUSE)
        if refused:
            raise UnacceptedReplyError(
                f"service {service} was answered {len(refused)} time(s) within {timeout} s, "
                f"but no answer was acceptable: {refused[0]}"
            )
        raise ServiceUnavailableError(
            f"no answer from service {service} within {timeout} s (is its node running and "
            "connected to this one?)"
        )

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            publishers = list(self._publishers.values())
            self._publishers.clear()
        for publisher in publishers:
            try:
                publisher.undeclare()
            except Exception:
                log.debug("undeclare failed", exc_info=True)
        self._session.close()

    def _check_open(self) -> None:
        if self._closed:
            raise BusClosedError("the Zenoh bus is closed")

    def __enter__(self) -> ZenohBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
