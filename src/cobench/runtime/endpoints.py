"""Zenoh endpoints (``tcp/127.0.0.1:7447``) and the rule that guards them.

Everything binds to loopback by default (docs/design.md §7). Listening anywhere else exposes the
bus to the network, so it needs a shared token, which Zenoh then checks on every connection.
"""

from __future__ import annotations

import ipaddress
import re
from collections.abc import Iterable

_PROTOCOLS = {"tcp", "udp", "tls", "quic", "ws", "unixsock-stream"}
_TOKEN = re.compile(r"^[\x21-\x7e]{8,256}$")


class EndpointError(ValueError):
    """An endpoint is malformed, or may not be used without a token."""


def parse_endpoint(endpoint: str) -> tuple[str, str]:
    """``(protocol, address)`` of ``proto/address[?metadata][#config]``; EndpointError if bad."""
    if not isinstance(endpoint, str) or "/" not in endpoint:
        raise EndpointError(
            f"an endpoint looks like 'tcp/127.0.0.1:7447' (protocol/address), got {endpoint!r}"
        )
    protocol, address = endpoint.split("/", 1)
    address = re.split(r"[?#]", address, maxsplit=1)[0]
    if protocol not in _PROTOCOLS:
        raise EndpointError(
            f"endpoint {endpoint!r}: protocol must be one of {sorted(_PROTOCOLS)}, got {protocol!r}"
        )
    if not address:
        raise EndpointError(f"endpoint {endpoint!r} has no address")
    return protocol, address


def is_loopback(endpoint: str) -> bool:
    """Whether ``endpoint`` can only be reached from this machine."""
    protocol, address = parse_endpoint(endpoint)
    if protocol == "unixsock-stream":
        return True
    host = address.rsplit(":", 1)[0] if ":" in address else address
    host = host.strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to anything


def check_token(token: str | None) -> str | None:
    """``token`` if usable (8-256 printable characters, no spaces), else EndpointError."""
    if token is not None and not _TOKEN.match(token):
        raise EndpointError(
            "the --token must be 8 to 256 printable ASCII characters without spaces"
        )
    return token


def require_token_beyond_loopback(listen: Iterable[str], token: str | None) -> None:
    """Refuse to listen beyond loopback without a ``--token``."""
    exposed = [endpoint for endpoint in listen if not is_loopback(endpoint)]
    if exposed and token is None:
        raise EndpointError(
            f"refusing to listen on {', '.join(exposed)} without --token: a non-loopback "
            "endpoint is reachable from the network, so every peer must present a shared token "
            "(start with --token SECRET, and give clients the same --token)"
        )
    check_token(token)
