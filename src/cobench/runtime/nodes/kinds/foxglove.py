"""Foxglove's live view as its own process: the bus's topics and the workbench's 3-D scene at
``ws://HOST:PORT`` over the Foxglove WebSocket protocol
(:class:`~cobench.runtime.foxglove.FoxgloveBridge`).

The Foxglove protocol has no authentication of its own, so the server listens on loopback
only; reach it from elsewhere through an SSH tunnel (``ssh -L 8765:127.0.0.1:8765 HOST``).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING

from cobench.runtime.endpoints import is_loopback
from cobench.runtime.nodes.serve import BusOptions, NodeHandle, serve

if TYPE_CHECKING:
    from cobench.runtime.bus import Bus


@dataclass(frozen=True, slots=True)
class FoxgloveOptions:
    """Where the Foxglove view serves and where it joins the bus.

    Attributes:
        host: the WebSocket address (a loopback address).
        port: the WebSocket port (0 to 65535; 0: any free one).
        bus: where it joins the bus.
    """

    host: str
    port: int
    bus: BusOptions


def run_foxglove(options: FoxgloveOptions) -> int:
    """The Foxglove view until SIGINT or SIGTERM: the exit code."""
    host = f"[{options.host}]" if ":" in options.host else options.host

    def check() -> None:
        if not is_loopback(f"tcp/{host}:{options.port}"):
            raise ValueError(
                f"--host {options.host}: the Foxglove protocol has no authentication, so the "
                "view listens on loopback only (use an SSH tunnel to reach it)"
            )
        if not 0 <= options.port <= 65535:
            raise ValueError(f"--port must be 0 to 65535, got {options.port}")

    def start(bus: Bus, stop: threading.Event) -> NodeHandle:
        from cobench.runtime.foxglove import FoxgloveBridge

        bridge = FoxgloveBridge(bus, host=options.host, port=options.port).start()
        return NodeHandle(bridge.stop)

    describe = f"Foxglove on ws://{host}:{options.port}"
    return serve("foxglove", options.bus, start, describe, check)
