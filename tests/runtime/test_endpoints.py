"""Endpoints and the loopback rule: parsing, what counts as loopback, the token requirement,
and Zenoh's token check on loopback connections.

Only loopback is ever contacted; the non-loopback endpoints here are string checks.
"""

from __future__ import annotations

import socket
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from cobench.runtime import ServiceUnavailableError
from cobench.runtime.endpoints import (
    EndpointError,
    check_token,
    is_loopback,
    parse_endpoint,
    require_token_beyond_loopback,
)
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

TOKEN = "s3cret-Token_42"


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


# -- parse_endpoint -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("endpoint", "expected"),
    [
        ("tcp/127.0.0.1:7447", ("tcp", "127.0.0.1:7447")),
        ("udp/127.0.0.1:7447", ("udp", "127.0.0.1:7447")),
        ("tls/localhost:7447", ("tls", "localhost:7447")),
        ("quic/127.0.0.1:7447", ("quic", "127.0.0.1:7447")),
        ("ws/127.0.0.1:8080", ("ws", "127.0.0.1:8080")),
        ("tcp/[::1]:7447", ("tcp", "[::1]:7447")),
        ("unixsock-stream//tmp/cobench.sock", ("unixsock-stream", "/tmp/cobench.sock")),
        ("tcp/127.0.0.1:7447?iface=lo", ("tcp", "127.0.0.1:7447")),
        ("tcp/127.0.0.1:7447#so_sndbuf=65000", ("tcp", "127.0.0.1:7447")),
        ("tcp/127.0.0.1:7447?iface=lo#so_sndbuf=65000", ("tcp", "127.0.0.1:7447")),
    ],
)
def test_parse_endpoint_accepts_the_zenoh_forms(endpoint: str, expected: tuple[str, str]) -> None:
    assert parse_endpoint(endpoint) == expected


@pytest.mark.parametrize(
    "endpoint",
    [
        "",
        "127.0.0.1:7447",
        "tcp",
        "tcp/",
        "tcp/?iface=lo",
        "tcp/#x=1",
        "http/127.0.0.1:80",
        "TCP/127.0.0.1:7447",
        "/127.0.0.1:7447",
        "unixsock/tmp/x.sock",
        None,
        7447,
    ],
)
def test_parse_endpoint_rejects_malformed_ones(endpoint: object) -> None:
    with pytest.raises(EndpointError, match="endpoint"):
        parse_endpoint(endpoint)  # type: ignore[arg-type]


def test_endpoint_error_names_the_protocols() -> None:
    with pytest.raises(EndpointError, match="tcp") as caught:
        parse_endpoint("http/127.0.0.1:80")
    assert "'http'" in str(caught.value)
    assert issubclass(EndpointError, ValueError)


# -- is_loopback --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "endpoint",
    [
        "tcp/127.0.0.1:7447",
        "tcp/127.5.5.5:7447",
        "udp/127.0.0.1:7447",
        "tcp/[::1]:7447",
        "tcp/localhost:7447",
        "tls/localhost:7447?iface=lo",
        "unixsock-stream//tmp/cobench.sock",
    ],
)
def test_loopback_endpoints(endpoint: str) -> None:
    assert is_loopback(endpoint)


@pytest.mark.parametrize(
    "endpoint",
    [
        "tcp/0.0.0.0:7447",
        "tcp/[::]:7447",
        "tcp/192.168.1.2:7447",
        "udp/224.0.0.224:7446",
        "tcp/10.0.0.1:7447",
        "tcp/example.com:7447",
        "tcp/localhost.example.com:7447",
        "tcp/127.0.0.1.nip.io:7447",
        "tcp/:7447",
    ],
)
def test_non_loopback_endpoints(endpoint: str) -> None:
    assert not is_loopback(endpoint)


def test_is_loopback_rejects_malformed_endpoints() -> None:
    with pytest.raises(EndpointError):
        is_loopback("localhost")


# -- the token rule -----------------------------------------------------------------------


@pytest.mark.parametrize("listen", [["tcp/0.0.0.0:7447"], ["tcp/127.0.0.1:7447", "tcp/[::]:1"]])
def test_listening_beyond_loopback_needs_a_token(listen: list[str]) -> None:
    with pytest.raises(EndpointError, match="--token") as caught:
        require_token_beyond_loopback(listen, None)
    assert listen[-1] in str(caught.value)
    assert "127.0.0.1" not in str(caught.value).split("without")[0]  # only the exposed ones


def test_loopback_needs_no_token() -> None:
    require_token_beyond_loopback(["tcp/127.0.0.1:7447", "unixsock-stream//tmp/x.sock"], None)
    require_token_beyond_loopback([], None)


@pytest.mark.parametrize("token", [TOKEN, "12345678", "x" * 256, "!#$%&'()*+,-./:;<=>?@[]^_{}~"])
def test_a_valid_token_allows_listening_beyond_loopback(token: str) -> None:
    require_token_beyond_loopback(["tcp/0.0.0.0:7447"], token)
    assert check_token(token) == token


@pytest.mark.parametrize(
    "token",
    ["", "short", "1234567", "has a space", "tab\there!", "x" * 257, "naïve-token", "a\n" * 5],
)
@pytest.mark.parametrize("listen", [["tcp/0.0.0.0:7447"], ["tcp/127.0.0.1:7447"]])
def test_bad_tokens_are_refused(token: str, listen: list[str]) -> None:
    with pytest.raises(EndpointError, match="--token must be 8 to 256"):
        require_token_beyond_loopback(listen, token)


def test_check_token_allows_none() -> None:
    assert check_token(None) is None


# -- ZenohOptions -------------------------------------------------------------------------


def test_zenoh_options_refuse_exposed_listen_before_opening_anything(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import zenoh

    def no_open(*args: object, **kwargs: object) -> None:
        raise AssertionError("a session was opened")

    monkeypatch.setattr(zenoh, "open", no_open)
    with pytest.raises(EndpointError, match="--token"):
        ZenohOptions(listen=("tcp/0.0.0.0:7447",))
    with pytest.raises(EndpointError, match="--token"):
        ZenohBus(ZenohOptions(listen=("tcp/0.0.0.0:7447",)))


def test_zenoh_options_validate_their_fields() -> None:
    with pytest.raises(EndpointError):
        ZenohOptions(connect=("127.0.0.1:7447",))
    with pytest.raises(EndpointError):
        ZenohOptions(listen=("tcp/127.0.0.1:7447",), token="short")
    with pytest.raises(ValueError, match="connect_timeout"):
        ZenohOptions(connect_timeout=0)
    # Connecting out needs no token, and an exposed listen with a token is allowed (not opened).
    ZenohOptions(connect=("tcp/192.168.1.2:7447",))
    ZenohOptions(listen=("tcp/0.0.0.0:7447",), token=TOKEN)


def test_connecting_to_nothing_raises_connection_error() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    started = time.monotonic()
    with pytest.raises(ConnectionError, match="--token"):
        ZenohBus(ZenohOptions(connect=(endpoint,), connect_timeout=0.5))
    assert time.monotonic() - started < 5.0


# -- token authentication on loopback -----------------------------------------------------


@pytest.fixture
def guarded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """A listener with ``TOKEN`` serving ``/whoami``; yields its endpoint."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with ZenohBus(ZenohOptions(listen=(endpoint,), token=TOKEN)) as listener:
        # The token's dictionary file is gone once the session is open.
        assert list(tmp_path.iterdir()) == []
        listener.serve("/whoami", lambda request, reply: reply(b"the manager"))
        yield endpoint


def test_a_client_with_the_token_can_call(guarded: str) -> None:
    with ZenohBus(ZenohOptions(connect=(guarded,), token=TOKEN, connect_timeout=1.0)) as client:
        deadline = time.monotonic() + 5.0
        while True:
            try:
                assert client.call("/whoami", b"", timeout=1.0) == b"the manager"
                break
            except ServiceUnavailableError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.005)


@pytest.mark.parametrize("token", [None, "wrong-token", TOKEN + "x"])
def test_a_client_without_the_token_cannot_connect(guarded: str, token: str | None) -> None:
    with pytest.raises(ConnectionError, match="same --token"):
        ZenohBus(ZenohOptions(connect=(guarded,), token=token, connect_timeout=1.0))
