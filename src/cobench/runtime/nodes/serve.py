"""How every ``cobench node`` process joins the bus and serves until it is stopped.

A node is told where to listen and whom to join through (:class:`BusOptions`); unless told,
it listens on an ephemeral loopback port, so that peers told about it (Zenoh's gossip) can
reach it, and joins through ``tcp/127.0.0.1:7447``. :func:`serve` checks its options, opens
the bus, starts the node, prints its ``<kind> node ready:`` line and waits for SIGINT or
SIGTERM (or the node's own end), then stops it: the process's exit code (0; 2 if it could not
start).
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from cobench.runtime.signals import stop_on_signals

if TYPE_CHECKING:
    from cobench.runtime.bus import Bus
    from cobench.runtime.identity import ServerVerifier
    from cobench.runtime.zenoh_bus import ZenohOptions

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where a node connects when told neither where to listen nor whom to join through (and
where the task tree manager listens unless told)."""

EPHEMERAL = "tcp/127.0.0.1:0"
"""Where a node listens unless told: any free loopback port."""


@dataclass(frozen=True, slots=True)
class BusOptions:
    """Where a node joins the bus, as given (the defaults are applied by :meth:`zenoh`).

    Attributes:
        listen: endpoints to accept connections on.
        connect: peers to join the bus through.
        token: the shared secret, required to listen beyond loopback; peers without it cannot
            connect.
        manager_key: the task tree manager's public key (``cobench manager-key``): a node that
            talks to the manager takes only what it signed. None: it takes any answer.
    """

    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    token: str | None = None
    manager_key: str | None = None

    def manager(self) -> ServerVerifier | None:
        """The verifier of :attr:`manager_key` (``ValueError`` if it is not a key)."""
        if self.manager_key is None:
            return None
        from cobench.runtime.identity import ServerVerifier

        return ServerVerifier(self.manager_key)

    def zenoh(self) -> ZenohOptions:
        """The Zenoh session's options after a node's defaults (``EndpointError`` if an
        endpoint or the token is refused)."""
        from cobench.runtime.zenoh_bus import ZenohOptions

        connect = self.connect
        if not self.listen and not connect:
            connect = (DEFAULT_ENDPOINT,)
        listen = self.listen or (EPHEMERAL,)
        return ZenohOptions(listen=listen, connect=connect, token=self.token)


@dataclass(frozen=True, slots=True)
class NodeHandle:
    """What a node's ``start`` gives back to :func:`serve`: how to stop it, and an event set
    when it ended by itself (``None``: it runs until stopped)."""

    close: Callable[[], None]
    done: threading.Event | None = None


StartNode = Callable[["Bus", threading.Event], NodeHandle]
"""Starts a node on the open bus; the event is set when the node is asked to stop."""


def serve(
    kind: str,
    bus: BusOptions,
    start: StartNode,
    describe: str,
    check: Callable[[], None] | None = None,
) -> int:
    """Check, open the bus, start the node, wait for a signal (or its end), stop: the exit
    code. The signal handlers are installed before anything is opened.

    Args:
        kind: the node's kind, in its messages (``cobench node KIND: ...``).
        bus: where it joins the bus.
        start: starts it on the open bus.
        describe: what it does, in its ready line.
        check: raises ``ValueError`` or ``FileNotFoundError`` (reported, exit 2) if the node
            cannot start, before the bus is opened.
    """
    with stop_on_signals() as stop:
        return _serve_until(kind, bus, start, describe, check, stop)


def _serve_until(
    kind: str,
    bus_options: BusOptions,
    start: StartNode,
    describe: str,
    check: Callable[[], None] | None,
    stop: threading.Event,
) -> int:
    from cobench.runtime.endpoints import EndpointError
    from cobench.runtime.zenoh_bus import ZenohBus

    name = f"cobench node {kind}"
    try:
        options = bus_options.zenoh()
        bus_options.manager()  # a bad --manager-key is refused before anything opens
        if check is not None:
            check()
    except (EndpointError, ValueError, FileNotFoundError) as error:
        print(f"{name}: {error}", file=sys.stderr)
        return 2
    try:
        bus = ZenohBus(options)
    except (ConnectionError, OSError) as error:
        print(f"{name}: {error}", file=sys.stderr)
        return 2
    try:
        node = start(bus, stop)
    except Exception as error:
        print(f"{name}: could not start: {error}", file=sys.stderr)
        bus.close()
        return 2
    where = f"listening on {', '.join(options.listen)}"
    if options.connect:
        where += f", joined through {', '.join(options.connect)}"
    print(f"{kind} node ready: {describe}; {where}", flush=True)
    try:
        while not stop.wait(0.5 if node.done is not None else None):
            if node.done is not None and node.done.is_set():
                break
    finally:
        node.close()
        bus.close()
    return 0
