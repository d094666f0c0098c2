"""The rosbridge WebSocket server: a ``RosbridgeGateway`` at ``ws://127.0.0.1:9090/``.

Built on the ``websockets`` library directly rather than FastAPI + uvicorn: the gateway is a
single WebSocket endpoint on its own port (the UI's FastAPI app is separate), and websockets
gives direct control of each connection's write buffer and closing handshake, which is what
disconnecting a stalled client without ever waiting on it needs, plus a clean start and stop
in a background thread, with no ASGI layer in between.

The server runs its own event loop in one background thread. Per client, one task reads
messages and hands them to the gateway, and one task sends what the gateway queued; the bus
side only ever wakes that task (``call_soon_threadsafe``), it never waits for it.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import logging
import socket
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from http import HTTPStatus
from typing import Protocol
from urllib.parse import parse_qs, urlsplit

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from cobench.runtime.endpoints import EndpointError, check_token, is_loopback
from cobench.runtime.rosbridge.session import ClientSession


class Gateway(Protocol):
    """What the server needs of the gateway it serves (``RosbridgeGateway`` is one): a session
    per connection, the messages of each, and whether it has closed."""

    max_message_bytes: int

    @property
    def closed(self) -> bool: ...

    def connect(self, wake: Callable[[], None], *, peer: str = "") -> ClientSession: ...

    def receive(self, session: ClientSession, data: str | bytes) -> None: ...

    def disconnect(self, session: ClientSession) -> None: ...


log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 9090
"""rosbridge_server's port."""

GOING_AWAY = 1001
_MAX_REASON_BYTES = 123  # RFC 6455: a close frame's reason fits in 123 bytes


@dataclass(eq=False)
class _Connection:
    ws: ServerConnection
    session: ClientSession | None = None
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    sender: asyncio.Task[None] | None = None
    closer: asyncio.Task[None] | None = None


class RosbridgeServer:
    """Serves a ``Gateway`` over WebSocket at the root path, in a background thread.

    Use it as a context manager (``with`` or ``async with``), or ``start()`` / ``stop()``.

    Args:
        gateway: the protocol and the bus behind it (not closed with the server).
        host: where to listen; 127.0.0.1 by default. Anything but loopback needs ``token``.
        port: the TCP port; 0 picks a free one (see ``port`` once started).
        token: a shared secret (8-256 printable characters) clients must present, as
            ``ws://host:port/?token=SECRET`` or an ``Authorization: Bearer SECRET`` header.
        close_timeout: seconds a closing handshake may take before the connection is cut.
        write_limit: bytes buffered per connection before its sender waits for the client.
        socket_send_buffer: the kernel send buffer of each connection (bytes), if set: a small
            one makes a stalled client's backlog show up in the gateway's queues, where
            visual messages are dropped oldest first, instead of in the kernel.
        ping_interval: seconds between keepalive pings (None: none); a client that stops
            answering is disconnected.
        allowed_origins: the web origins (``http://127.0.0.1:8080``) whose pages may
            connect. A browser always sends its page's ``Origin``, and any page may try to
            open a WebSocket to loopback, so requests with any other ``Origin`` are refused
            (403); clients that are not browsers (roslibpy) send none and are let in.
        batch: messages a sender takes from its client's queue at a time.

    Raises:
        EndpointError (a ValueError): ``host`` is beyond loopback and no ``token`` is given.
    """

    def __init__(
        self,
        gateway: Gateway,
        *,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        token: str | None = None,
        close_timeout: float = 1.0,
        write_limit: int = 64 * 1024,
        socket_send_buffer: int | None = None,
        ping_interval: float | None = 20.0,
        batch: int = 64,
        allowed_origins: Iterable[str] = (),
    ) -> None:
        if not is_loopback(f"tcp/{host}:{port}") and token is None:
            raise EndpointError(
                f"refusing to serve rosbridge on {host or '*'}:{port} without --token: an "
                "address beyond loopback is reachable from the network, so clients must present "
                "a shared token (start with --token SECRET; clients connect to "
                "ws://HOST:PORT/?token=SECRET)"
            )
        check_token(token)
        if not 0 <= port <= 65535:
            raise ValueError(f"port must be 0 (any free port) to 65535, got {port}")
        self.gateway = gateway
        self.host = host
        self.token = token
        self.close_timeout = close_timeout
        self.write_limit = write_limit
        self.socket_send_buffer = socket_send_buffer
        self.ping_interval = ping_interval
        self.batch = batch
        self.allowed_origins = frozenset(allowed_origins)
        self._requested_port = port
        self._port: int | None = None
        self._thread: threading.Thread | None = None
        self._started = threading.Event()
        self._error: BaseException | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stopping: asyncio.Event | None = None
        self._connections: set[_Connection] = set()

    # -- lifecycle ----------------------------------------------------------------------

    @property
    def port(self) -> int:
        """The port listened on (the one picked when started with port 0)."""
        if self._port is None:
            raise RuntimeError("the rosbridge server is not running")
        return self._port

    @property
    def url(self) -> str:
        """``ws://host:port/``, for clients."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}/"

    def start(self) -> RosbridgeServer:
        """Listen, in a background thread; returns once clients can connect."""
        if self._thread is not None:
            raise RuntimeError("the rosbridge server is already running")
        self._started.clear()
        self._thread = threading.Thread(target=self._run, name="rosbridge-server", daemon=True)
        self._thread.start()
        self._started.wait()
        error, self._error = self._error, None
        if error is not None:
            self._thread.join()
            self._thread = None
            raise error
        log.info("rosbridge listening on %s", self.url)
        return self

    def stop(self) -> None:
        """Close every connection and stop listening; returns once the thread is gone."""
        thread, loop, stopping = self._thread, self._loop, self._stopping
        if thread is None:
            return
        if loop is not None and stopping is not None:
            with contextlib.suppress(RuntimeError):  # the loop is already gone
                loop.call_soon_threadsafe(stopping.set)
        thread.join(timeout=10 + 4 * self.close_timeout)
        if thread.is_alive():
            raise RuntimeError("the rosbridge server did not stop in time")
        self._thread = None
        self._port = None

    def __enter__(self) -> RosbridgeServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    async def __aenter__(self) -> RosbridgeServer:
        return await asyncio.to_thread(self.start)

    async def __aexit__(self, *exc: object) -> None:
        await asyncio.to_thread(self.stop)

    # -- the server's thread ------------------------------------------------------------

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as error:  # pragma: no cover - reported to start() if early
            if not self._started.is_set():
                self._error = error
                self._started.set()
            else:
                log.exception("the rosbridge server failed")
        finally:
            self._loop = None
            self._stopping = None

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stopping = asyncio.Event()
        try:
            server = await serve(
                self._handle,
                self.host,
                self._requested_port,
                process_request=self._process_request,
                max_size=self.gateway.max_message_bytes,
                write_limit=self.write_limit,
                close_timeout=self.close_timeout,
                ping_interval=self.ping_interval,
                # As rosbridge_server: no per-message deflate, which would cost CPU on this
                # loop for every message to every client (point clouds included).
                compression=None,
            )
        except Exception as error:
            self._error = error
            self._started.set()
            return
        self._port = _bound_port(server)
        self._started.set()
        try:
            await self._stopping.wait()
        finally:
            await self._shutdown(server)

    async def _shutdown(self, server: Server) -> None:
        connections = list(self._connections)
        await asyncio.gather(
            *(self._close(c, GOING_AWAY, "server shutting down") for c in connections),
            return_exceptions=True,
        )
        server.close()
        try:
            async with asyncio.timeout(2 * self.close_timeout + 1):
                await server.wait_closed()
        except TimeoutError:
            log.warning("rosbridge: some connections did not close in time")

    def _process_request(self, connection: ServerConnection, request: Request) -> Response | None:
        url = urlsplit(request.path)
        if url.path not in ("", "/"):
            return connection.respond(
                HTTPStatus.NOT_FOUND, "the rosbridge WebSocket is at the root path /\n"
            )
        if self.gateway.closed:
            return connection.respond(
                HTTPStatus.SERVICE_UNAVAILABLE, "the rosbridge gateway is closed\n"
            )
        origin = request.headers.get("Origin")
        if origin is not None and origin not in self.allowed_origins:
            # browsers let any page open a WebSocket to 127.0.0.1: only the UI's own pages
            # (and clients that are not browsers, which send no Origin) may drive the robot
            return connection.respond(
                HTTPStatus.FORBIDDEN,
                f"pages from {origin} may not connect to this rosbridge server; only "
                f"{sorted(self.allowed_origins) or 'clients that send no Origin'} may\n",
            )
        if self.token is not None and not _token_ok(self.token, url.query, request.headers):
            return connection.respond(
                HTTPStatus.UNAUTHORIZED,
                "this rosbridge server needs its token: connect to ws://HOST:PORT/?token=SECRET "
                "(or send 'Authorization: Bearer SECRET')\n",
            )
        return None

    async def _handle(self, ws: ServerConnection) -> None:
        loop = asyncio.get_running_loop()
        conn = _Connection(ws)

        def wake() -> None:  # from any thread, never blocking
            with contextlib.suppress(RuntimeError):  # the loop has stopped: nothing to wake
                loop.call_soon_threadsafe(self._poke, conn)

        try:
            session = self.gateway.connect(wake, peer=_peer(ws))
        except RuntimeError as error:
            await self._close(conn, GOING_AWAY, str(error))
            return
        conn.session = session
        if self.socket_send_buffer is not None:
            sock = ws.transport.get_extra_info("socket")
            if sock is not None:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.socket_send_buffer)
        self._connections.add(conn)
        conn.sender = asyncio.create_task(self._send(conn, session))
        try:
            async for data in ws:
                self.gateway.receive(session, data)
        except ConnectionClosed:
            pass
        finally:
            self._connections.discard(conn)
            await self._close(conn, 1000, "")
            self.gateway.disconnect(session)

    def _poke(self, conn: _Connection) -> None:
        conn.ready.set()
        session = conn.session
        if session is not None and session.close_request is not None:
            self._close(conn, *session.close_request)

    async def _send(self, conn: _Connection, session: ClientSession) -> None:
        ws = conn.ws
        try:
            while True:
                frames = session.pull(self.batch)
                if frames:
                    for frame in frames:
                        await ws.send(frame, text=True)
                    continue
                if session.close_request is not None or not session.is_open:
                    return
                await conn.ready.wait()
                conn.ready.clear()
        except ConnectionClosed:
            return

    def _close(self, conn: _Connection, code: int, reason: str) -> asyncio.Task[None]:
        """Stop the connection's sender and close it (once), cutting it if the client stalls."""
        if conn.closer is None:
            conn.closer = asyncio.get_running_loop().create_task(
                self._close_now(conn, code, reason)
            )
        return conn.closer

    async def _close_now(self, conn: _Connection, code: int, reason: str) -> None:
        sender = conn.sender
        if sender is not None and not sender.done():
            sender.cancel()
        if sender is not None:
            await asyncio.gather(sender, return_exceptions=True)
        reason = reason.encode("utf-8")[:_MAX_REASON_BYTES].decode("utf-8", errors="ignore")
        try:
            async with asyncio.timeout(self.close_timeout):
                await conn.ws.close(code, reason)
        except TimeoutError:  # a client that does not read never completes the handshake
            conn.ws.transport.abort()
        except Exception:
            log.exception("rosbridge: error while closing a connection")
            conn.ws.transport.abort()


def serve_rosbridge(
    gateway: Gateway,
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_PORT,
    *,
    token: str | None = None,
    close_timeout: float = 1.0,
    socket_send_buffer: int | None = None,
) -> RosbridgeServer:
    """Start serving ``gateway`` at ``ws://host:port/`` in a background thread.

    Returns the running server (``server.port`` is the actual port when ``port`` is 0); call
    ``server.stop()`` to shut it down. Beyond loopback a ``token`` is required.
    """
    return RosbridgeServer(
        gateway,
        host=host,
        port=port,
        token=token,
        close_timeout=close_timeout,
        socket_send_buffer=socket_send_buffer,
    ).start()


def _bound_port(server: Server) -> int:
    for sock in server.sockets:
        name = sock.getsockname()
        return int(name[1])
    raise RuntimeError("the rosbridge server has no listening socket")


def _token_ok(token: str, query: str, headers: Headers) -> bool:
    given = parse_qs(query).get("token", [""])[0]
    if not given:
        authorization = headers.get("Authorization", "")
        scheme, _, value = authorization.partition(" ")
        given = value.strip() if scheme.lower() == "bearer" else ""
    return bool(given) and hmac.compare_digest(given.encode("utf-8"), token.encode("utf-8"))


def _peer(ws: ServerConnection) -> str:
    address = ws.remote_address
    if isinstance(address, tuple) and len(address) >= 2:
        return f"{address[0]}:{address[1]}"
    return str(address)
