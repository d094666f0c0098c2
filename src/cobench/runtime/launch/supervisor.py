"""The launcher's supervisor: it runs the nodes of a launch file
(:class:`~cobench.runtime.launch.spec.LaunchSpec`) as subprocesses, prefixes their lines,
restarts them as their ``restart`` says and stops them together.

Each node's lines go out prefixed with ``[name]`` (stdout to stdout, stderr to stderr); the
supervisor's own lines start with ``[launch]``. It holds the Zenoh session the nodes join
through (the seed, at the file's ``endpoint``). A node that exits is restarted after a
back-off (:class:`~cobench.runtime.launch.spec.Backoff`); one that keeps failing is reported,
and still restarted. Stopping sends every node SIGTERM, then SIGKILL after ``stop_timeout``
seconds (at once when asked twice). On Linux, the nodes get SIGTERM if the launcher itself
dies, so a launcher killed with ``kill -9`` leaves no orphans behind.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import IO, Any

from cobench.runtime.endpoints import EndpointError
from cobench.runtime.launch.spec import LaunchError, LaunchSpec, NodeSpec, Restart


def _parent_death_signal() -> Callable[[], None] | None:
    """A ``preexec_fn`` making the child get SIGTERM when the launcher dies (Linux), so a
    launcher killed with ``kill -9`` leaves no orphan nodes behind."""
    if not sys.platform.startswith("linux"):
        return None
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        prctl = ctypes.CDLL(name, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    pr_set_pdeathsig = 1

    def setup() -> None:
        prctl(pr_set_pdeathsig, int(signal.SIGTERM), 0, 0, 0)

    return setup


@dataclass(eq=False)
class _Child:
    spec: NodeSpec
    process: subprocess.Popen[bytes] | None = None
    started: float = 0.0
    failures: int = 0
    restarts: int = 0
    next_start: float | None = 0.0
    last_code: int | None = None
    reported: bool = False
    readers: list[threading.Thread] = field(default_factory=list)
    pids: list[int] = field(default_factory=list)

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None


def describe_exit(code: int) -> str:
    """``code 1`` or ``signal SIGKILL`` for a ``Popen.returncode``."""
    if code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"code {code}"


class Supervisor:
    """Runs the nodes of a :class:`LaunchSpec` until :meth:`stop` (or they all end).

    Args:
        spec: the checked launch file.
        out, err: where the nodes' prefixed lines and the launcher's own lines go.
        seed: hold the Zenoh session at ``spec.endpoint`` that the nodes join through.
        clock: seconds, monotonic.
        finish_with: the name of a node whose end ends the run: once it has exited and will
            not be restarted, the others are stopped and :meth:`run` returns 0 if it
            exited cleanly, else 1 (``cobench run --distributed``: the simulator).
    """

    def __init__(
        self,
        spec: LaunchSpec,
        *,
        out: IO[str] | None = None,
        err: IO[str] | None = None,
        seed: bool = True,
        clock: Callable[[], float] = time.monotonic,
        finish_with: str | None = None,
    ) -> None:
        names = [node.name for node in spec.nodes]
        if finish_with is not None and finish_with not in names:
            raise LaunchError(f"finish_with names no node: {finish_with!r} is not in {names}")
        self.finish_with = finish_with
        self.spec = spec
        self.out = out if out is not None else sys.stdout
        self.err = err if err is not None else sys.stderr
        self.seed = seed
        self.clock = clock
        self.children = [_Child(node) for node in spec.nodes]
        self._write_lock = threading.Lock()
        self._stop = threading.Event()
        self._force = threading.Event()
        self._setup = _parent_death_signal()
        self._bus: Any = None

    # -- control ----------------------------------------------------------------------------

    def stop(self) -> None:
        """Ask every node to stop (SIGTERM, then SIGKILL after ``stop_timeout``); called again,
        kill at once. Safe from a signal handler."""
        if self._stop.is_set():
            self._force.set()
        self._stop.set()

    def log(self, message: str) -> None:
        """One ``[launch]`` line on ``err``."""
        self._write(self.err, f"[launch] {message}\n")

    def _write(self, stream: IO[str], text: str) -> None:
        with self._write_lock:
            try:
                stream.write(text)
                stream.flush()
            except (OSError, ValueError):  # the reader went away
                pass

    # -- the loop ---------------------------------------------------------------------------

    def run(self) -> int:
        """Start the nodes and supervise them; the exit code (0 after :meth:`stop`)."""
        if self.seed:
            try:
                self._open_seed()
            except (ConnectionError, OSError, EndpointError) as error:
                self.log(f"could not listen on {self.spec.endpoint}: {error}")
                return 2
        self.log(
            f"{len(self.children)} node(s) from {self.spec.source}; bus at {self.spec.endpoint}"
            + (" (token required)" if self.spec.token else "")
        )
        try:
            while not self._stop.is_set():
                now = self.clock()
                for child in self.children:
                    if child.process is not None and child.process.poll() is not None:
                        self._exited(child, now)
                    if child.next_start is not None and now >= child.next_start:
                        self._start(child)
                final = self._finished()
                if final is not None:
                    self.log(f"{self.finish_with} ended ({describe_exit(final)}); stopping")
                    return 0 if final == 0 else 1
                if all(c.process is None and c.next_start is None for c in self.children):
                    clean = all(c.last_code == 0 for c in self.children)
                    self.log("no node is running or will be restarted; exiting")
                    return 0 if clean else 1
                self._stop.wait(0.05)
            return 0
        finally:
            self._shutdown()

    def _finished(self) -> int | None:
        """The exit code of the ``finish_with`` node once it has ended for good."""
        for child in self.children:
            if child.spec.name == self.finish_with:
                ended = child.process is None and child.next_start is None
                return child.last_code if ended and child.last_code is not None else None
        return None

    def processes(self) -> list[dict[str, Any]]:
        """One entry per node: name, kind, pid (the latest process), every pid, restarts,
        whether it is running now, and the last exit code (``None`` until one has ended:
        a node restarted after a crash keeps its predecessor's)."""
        return [
            {
                "name": child.spec.name,
                "kind": child.spec.kind,
                "pid": child.pids[-1] if child.pids else None,
                "pids": list(child.pids),
                "restarts": child.restarts,
                "exit": child.last_code,
                "running": child.running,
            }
            for child in self.children
        ]

    def _open_seed(self) -> None:
        from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

        self._bus = ZenohBus(ZenohOptions(listen=(self.spec.endpoint,), token=self.spec.token))

    def _environment(self, spec: NodeSpec) -> dict[str, str]:
        env = dict(os.environ)
        env["PYTHONUNBUFFERED"] = "1"
        env["COBENCH_ENDPOINT"] = self.spec.endpoint
        if self.spec.token is not None:
            env["COBENCH_TOKEN"] = self.spec.token
        env.update(spec.env)
        return env

    def _start(self, child: _Child) -> None:
        spec = child.spec
        child.next_start = None
        try:
            process = subprocess.Popen(
                list(spec.argv),
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                env=self._environment(spec),
                process_group=0,
                preexec_fn=self._setup,
            )
        except OSError as error:
            self.log(f"could not start {spec.name}: {error}")
            child.last_code = 127
            self._schedule(child, self.clock(), started=False)
            return
        child.process = process
        child.pids.append(process.pid)
        child.started = self.clock()
        assert process.stdout is not None
        assert process.stderr is not None
        child.readers = [
            self._reader(spec.name, process.stdout, self.out),
            self._reader(spec.name, process.stderr, self.err),
        ]
        again = f" (restart {child.restarts})" if child.restarts else ""
        self.log(f"started {spec.name} (pid {process.pid}){again}: {' '.join(spec.argv)}")

    def _reader(self, name: str, pipe: IO[bytes], stream: IO[str]) -> threading.Thread:
        prefix = f"[{name}] "

        def pump() -> None:
            with pipe:
                for raw in iter(pipe.readline, b""):
                    text = raw.decode("utf-8", errors="replace").rstrip("\r\n")
                    self._write(stream, prefix + text + "\n")

        thread = threading.Thread(target=pump, name=f"log-{name}", daemon=True)
        thread.start()
        return thread

    def _exited(self, child: _Child, now: float) -> None:
        process = child.process
        assert process is not None
        assert process.returncode is not None
        code = process.returncode
        child.process = None
        child.last_code = code
        for reader in child.readers:
            reader.join(timeout=1.0)
        up = now - child.started
        self.log(f"{child.spec.name} exited with {describe_exit(code)} after {up:.1f} s")
        self._schedule(child, now, started=True, up=up)

    def _schedule(self, child: _Child, now: float, *, started: bool, up: float = 0.0) -> None:
        spec, code = child.spec, child.last_code
        restart = (
            spec.restart is Restart.ALWAYS
            or (spec.restart is Restart.ON_FAILURE and code != 0)
            or (spec.restart is Restart.ON_CRASH and code is not None and code < 0)
        )
        if not restart:
            why = "it exited cleanly" if code == 0 else f"restart: {spec.restart.value}"
            self.log(f"{spec.name} is not restarted ({why})")
            return
        if spec.max_restarts is not None and child.restarts >= spec.max_restarts:
            self.log(
                f"{spec.name} is not restarted (it was restarted {child.restarts} times: "
                f"max_restarts {spec.max_restarts})"
            )
            return
        backoff = self.spec.backoff
        if started and up >= backoff.reset_after:
            child.failures, child.reported = 0, False
        child.failures += 1
        delay = backoff.delay(child.failures)
        child.restarts += 1
        child.next_start = now + delay
        if child.failures >= backoff.report_after and not child.reported:
            child.reported = True
            self.log(
                f"{spec.name} keeps failing: {child.failures} exits in a row within "
                f"{backoff.reset_after:g} s of starting, the last with "
                f"{describe_exit(code if code is not None else 0)}; still restarting it, "
                f"at most every {backoff.maximum:g} s"
            )
        self.log(f"restarting {spec.name} in {delay:g} s (restart {child.restarts})")

    def _shutdown(self) -> None:
        running = [c for c in self.children if c.running]
        for child in self.children:
            child.next_start = None
        for child in running:
            self._signal(child, signal.SIGTERM)
        if running:
            self.log(f"stopping {len(running)} node(s)")
        asked = self.clock()
        deadline = asked + self.spec.stop_timeout
        while any(c.running for c in running) and self.clock() < deadline:
            if self._force.wait(0.05):
                break
        for child in running:
            if child.running:
                self.log(f"{child.spec.name} did not stop in time: SIGKILL")
                self._signal(child, signal.SIGKILL)
        for child in running:
            assert child.process is not None
            try:
                code = child.process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                continue
            for reader in child.readers:
                reader.join(timeout=2.0)
            took = self.clock() - asked
            self.log(f"{child.spec.name} stopped ({describe_exit(code)}) in {took:.1f} s")
            child.process = None
            child.last_code = code
        if self._bus is not None:
            self._bus.close()
            self._bus = None

    @staticmethod
    def _signal(child: _Child, sig: int) -> None:
        process = child.process
        if process is None or process.poll() is not None:
            return
        try:
            os.killpg(process.pid, sig)  # the node and anything it started
        except (ProcessLookupError, PermissionError):
            with contextlib.suppress(ProcessLookupError):
                process.send_signal(sig)
