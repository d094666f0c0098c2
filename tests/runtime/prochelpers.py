"""Shared helpers of the tests that run cobench processes: free ports, polling, commands,
child processes with their output in files."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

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


@dataclass
class Proc:
    """A child process with its output in files."""

    process: subprocess.Popen[bytes]
    out: Path
    err: Path

    def text(self) -> str:
        return self.out.read_text(errors="replace")

    def errors(self) -> str:
        return self.err.read_text(errors="replace")

    def wait_ready(self, marker: str = "ready", deadline: float = 30.0) -> Proc:
        """Until ``marker`` is on its stdout; fail with its stderr if it exits first."""
        end = time.monotonic() + deadline
        while marker not in self.text():
            if self.process.poll() is not None:
                pytest.fail(
                    f"{self.process.args} exited {self.process.returncode}: {self.errors()}"
                )
            if time.monotonic() > end:
                pytest.fail(f"not ready in {deadline} s: {self.errors()}")
            time.sleep(0.02)
        return self

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 15.0) -> int:
        if self.process.poll() is None:
            self.process.send_signal(sig)
        return self.process.wait(timeout=timeout)


class Procs:
    """Every child process of a test, killed and reaped at :meth:`cleanup`."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.children: list[subprocess.Popen[bytes]] = []

    def spawn(self, argv: Sequence[str], env: Mapping[str, str] | None = None) -> Proc:
        """Start ``argv`` (with ``env`` as its whole environment, if given)."""
        k = len(self.children) + 1
        out, err = self.root / f"proc{k}.out", self.root / f"proc{k}.err"
        with out.open("wb") as out_file, err.open("wb") as err_file:
            process = subprocess.Popen(
                list(argv),
                stdin=subprocess.DEVNULL,
                stdout=out_file,
                stderr=err_file,
                env=None if env is None else dict(env),
            )
        self.children.append(process)
        return Proc(process, out, err)

    def cleanup(self) -> None:
        for process in self.children:
            if process.poll() is None:
                process.kill()
            process.wait(timeout=10)
