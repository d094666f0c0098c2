"""The rosbridge v2 WebSocket gateway as its own process: roslibjs and roslibpy clients at
``ws://HOST:PORT/`` onto the bus (:class:`~cobench.runtime.rosbridge.gateway.RosbridgeGateway`).

Beyond loopback, both the WebSocket and the Zenoh side need the token (clients:
``ws://HOST:PORT/?token=SECRET``).
"""

from __future__ import annotations

import os
import sys
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING

from cobench.runtime.nodes.serve import BusOptions, NodeHandle, serve

if TYPE_CHECKING:
    from cobench.runtime.bus import Bus


@dataclass(frozen=True, slots=True)
class GatewayOptions:
    """Where the gateway serves, to whom, signing as whom.

    Attributes:
        host: the WebSocket address.
        port: the WebSocket port (0 to 65535).
        allow_origin: the web origins whose pages may connect.
        agent_keys: ``AGENT=KEY`` pairs: sign the web users' ``/task_tree/adjust`` calls as
            AGENT with KEY and refuse every other agent (empty: ``$COBENCH_GATEWAY_KEYS``, as
            ``AGENT=KEY,AGENT=KEY``; neither: sign nothing).
        bus: where it joins the bus.
    """

    host: str
    port: int
    allow_origin: tuple[str, ...]
    agent_keys: tuple[str, ...]
    bus: BusOptions


def run_gateway(options: GatewayOptions) -> int:
    """The rosbridge gateway until SIGINT or SIGTERM: the exit code."""
    from cobench.runtime.auth import parse_agent_keys
    from cobench.runtime.endpoints import require_token_beyond_loopback

    host = f"[{options.host}]" if ":" in options.host else options.host
    from_env = os.environ.get("COBENCH_GATEWAY_KEYS")
    try:
        if options.agent_keys:
            keys: dict[str, str] | None = parse_agent_keys(options.agent_keys, "--agent-key")
        elif from_env:
            keys = parse_agent_keys(from_env.split(","), "$COBENCH_GATEWAY_KEYS")
        else:
            keys = None
    except ValueError as error:
        print(f"cobench node gateway: {error}", file=sys.stderr)
        return 2
    agents = "" if keys is None else ", signing as " + ", ".join(repr(a) for a in sorted(keys))

    def check() -> None:
        require_token_beyond_loopback([f"tcp/{host}:{options.port}"], options.bus.token)
        if not 0 <= options.port <= 65535:
            raise ValueError(f"--port must be 0 to 65535, got {options.port}")

    def start(bus: Bus, stop: threading.Event) -> NodeHandle:
        from cobench.runtime.rosbridge.gateway import RosbridgeGateway, RosbridgeServer

        gateway = RosbridgeGateway(bus, keys=keys)
        try:
            server = RosbridgeServer(
                gateway,
                host=options.host,
                port=options.port,
                token=options.bus.token,
                allowed_origins=options.allow_origin,
            ).start()
        except BaseException:
            gateway.close()
            raise

        def close() -> None:
            server.stop()
            gateway.close()

        return NodeHandle(close)

    describe = f"rosbridge on ws://{host}:{options.port}/{agents}"
    return serve("gateway", options.bus, start, describe, check)
