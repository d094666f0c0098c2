"""Shared helpers of the tests that run cobench processes: free ports, polling, commands."""

from __future__ import annotations

import socket
import sys
import time
from collections.abc import Callable

import pytest


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def loopback() -> str:
    """A Zenoh endpoint on a free loopback port."""
    return f"tcp/127.0.0.1:{free_port()}"


def wait_for(predicate: Callable[[], bool], deadline: float, what: str) -> None:
    """Poll ``predicate`` until it holds; fail naming ``what`` after ``deadline`` seconds."""
    end = time.monotonic() + deadline
    while not predicate():
        if time.monotonic() > end:
            pytest.fail(f"timed out after {deadline} s waiting for {what}")
        time.sleep(0.02)


def cobench(*args: str) -> list[str]:
    """The command line of ``cobench ARGS`` with this interpreter."""
    return [sys.executable, "-m", "cobench", *args]
