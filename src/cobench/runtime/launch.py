"""``cobench launch FILE``: start a set of nodes, supervise them, stop them together.

A launch file (YAML) names the nodes::

    endpoint: tcp/127.0.0.1:7447      # where the launcher's bus listens (the nodes' seed)
    token: null                       # or a secret; $COBENCH_TOKEN / --token also work
    nodes:
      - name: taskmanager
        kind: taskmanager             # a `cobench node` kind ...
        args: [--task, construction]
        restart: on-failure           # on-failure (default) | on-crash | always | never
        max_restarts: 10              # optional: then left ended (default: no limit)
      - name: logger
        command: [python, -c, "..."]  # ... or any command (cobench / python: this one's)
        env: {LOG_LEVEL: debug}

Everything is checked before anything starts (unknown keys, duplicate names, unknown kinds,
a kind's arguments, the token rule). Each node runs as a subprocess (``kind`` nodes as
``python -m cobench.runtime.nodes.commands KIND ...``, i.e. ``cobench node KIND ...``), each
line it writes prefixed with ``[name]`` (stdout to stdout, stderr to stderr); the launcher's own
lines start with ``[launch]``.

**The bus.** The launcher itself holds a Zenoh session listening on ``endpoint``: it is the
seed every ``kind`` node joins through (``--connect ENDPOINT``), each node listening on an
ephemeral port of the same host (``--listen tcp/HOST:0``) so that Zenoh's gossip links every
pair directly. A node that restarts finds the others again through the seed, and so does any
client connected to ``endpoint`` (``cobench tasks show --connect tcp/127.0.0.1:7447``). A
``kind`` node whose ``args`` give ``--listen`` or ``--connect`` is left as written.

**Supervision.** A node that exits is restarted as its ``restart`` says (``on-failure``: on a
non-zero exit or a signal; ``on-crash``: on a signal only) after a back-off of 0.5 s,
doubling up to 10 s, reset once it has stayed up 30 s; after 5 quick exits in a row it is
reported as failing (and still restarted).
``never`` nodes that end stay ended; the launcher exits by itself once no node runs or will
(0 if the last exits were all clean, else 1).

**Stopping.** SIGINT or SIGTERM: every node gets SIGTERM, and SIGKILL if it is still running
``stop_timeout`` s later (a second signal kills at once); then exit 0.

Without the ``cobench`` command wired up, ``python -m cobench.runtime.launch FILE`` is the same.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import ctypes.util
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from importlib import resources
from pathlib import Path
from typing import IO, Any

from cobench.runtime.endpoints import (
    EndpointError,
    check_token,
    parse_endpoint,
    require_token_beyond_loopback,
)
from cobench.runtime.signals import stop_on_signals

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
NODE_MODULE = "cobench.runtime.nodes.commands"
"""The module that runs ``cobench node`` without the ``cobench`` command."""

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_TOP_KEYS = ("nodes", "endpoint", "token", "stop_timeout", "backoff")
_NODE_KEYS = ("name", "kind", "command", "args", "restart", "max_restarts", "env")
_BACKOFF_KEYS = ("initial", "maximum", "reset_after", "report_after")


class LaunchError(ValueError):
    """A launch file is malformed; the message names the file, the node and the key."""


class Restart(StrEnum):
    """When a node that exited is started again."""

    ON_FAILURE = "on-failure"
    """After a non-zero exit or a death by signal; a clean exit (0) ends it."""

    ALWAYS = "always"
    """After any exit."""

    ON_CRASH = "on-crash"
    """After a death by signal only (``kill -9``, a segfault): an exit, clean or not, is the
    node's own verdict and ends it (a resumable simulator that reported a failure)."""

    NEVER = "never"
    """Never: an exit ends it."""


@dataclass(frozen=True, slots=True)
class Backoff:
    """Waits between restarts: ``initial`` s, doubling up to ``maximum`` s, back to
    ``initial`` once a node stayed up ``reset_after`` s; ``report_after`` quick exits in a
    row get the node reported as failing."""

    initial: float = 0.5
    maximum: float = 10.0
    reset_after: float = 30.0
    report_after: int = 5

    def __post_init__(self) -> None:
        for name in ("initial", "maximum", "reset_after"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise LaunchError(f"backoff.{name} must be a number of seconds, got {value!r}")
            if not (math.isfinite(value) and value > 0):
                raise LaunchError(f"backoff.{name} must be > 0 s, got {value!r}")
        if self.maximum < self.initial:
            raise LaunchError(
                f"backoff.maximum ({self.maximum}) must be at least backoff.initial "
                f"({self.initial})"
            )
        count = self.report_after
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise LaunchError(f"backoff.report_after must be an int >= 1, got {count!r}")

    def delay(self, failures: int) -> float:
        """Seconds to wait before the restart that follows ``failures`` quick exits (>= 1)."""
        return float(min(self.maximum, self.initial * 2.0 ** max(0, failures - 1)))


@dataclass(frozen=True, slots=True)
class NodeSpec:
    """One node of a launch file, its command resolved.

    Attributes:
        name: its name, the prefix of its log lines.
        argv: the command line run.
        restart: when it is started again.
        env: variables added to the launcher's environment.
        kind: the ``cobench node`` kind, or None for a plain command.
        max_restarts: restarts after which it is left ended (None: no limit), so a node
            that dies the same way every time does not hold its launch open for ever.
    """

    name: str
    argv: tuple[str, ...]
    restart: Restart = Restart.ON_FAILURE
    env: Mapping[str, str] = field(default_factory=dict)
    kind: str | None = None
    max_restarts: int | None = None


@dataclass(frozen=True, slots=True)
class LaunchSpec:
    """A checked launch file."""

    nodes: tuple[NodeSpec, ...]
    endpoint: str = DEFAULT_ENDPOINT
    token: str | None = None
    stop_timeout: float = 5.0
    backoff: Backoff = Backoff()
    source: str = "<launch>"


# -- reading a launch file ------------------------------------------------------------------


def shipped_launch_files() -> tuple[str, ...]:
    """Names of the launch files shipped with cobench (``cobench launch NAME``)."""
    folder = resources.files("cobench.data").joinpath("launch")
    return tuple(
        sorted(
            entry.name.rsplit(".", 1)[0]
            for entry in folder.iterdir()
            if entry.name.endswith(".yaml")
        )
    )


def load_launch(name_or_path: str | os.PathLike[str], *, token: str | None = None) -> LaunchSpec:
    """Read and check a launch file: a path, or the name of a shipped one (``workbench``).

    ``token`` (from ``--token`` or ``$COBENCH_TOKEN``) is used when the file names none.
    """
    import yaml

    path = Path(name_or_path)
    if path.is_file():
        text, source = path.read_text(), str(path)
    elif _NAME.match(str(name_or_path)) and str(name_or_path) in shipped_launch_files():
        entry = resources.files("cobench.data").joinpath("launch", f"{name_or_path}.yaml")
        text, source = entry.read_text(), f"{name_or_path} (shipped)"
    else:
        raise LaunchError(
            f"no launch file at {str(name_or_path)!r} (shipped ones: "
            f"{', '.join(shipped_launch_files())})"
        )
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise LaunchError(f"{source}: not valid YAML: {error}") from None
    return parse_launch(document, source=source, token=token)


def parse_launch(
    document: Any, *, source: str = "<launch>", token: str | None = None
) -> LaunchSpec:
    """Check a launch document (the parsed YAML) and resolve its commands."""
    if not isinstance(document, dict):
        raise LaunchError(f"{source}: expected a mapping with 'nodes', got {_kind(document)}")
    _unknown(document, _TOP_KEYS, source)
    endpoint = document.get("endpoint", DEFAULT_ENDPOINT)
    if not isinstance(endpoint, str):
        raise LaunchError(f"{source}: 'endpoint' must be a string like {DEFAULT_ENDPOINT!r}")
    file_token = document.get("token")
    if file_token is not None and not isinstance(file_token, str):
        raise LaunchError(f"{source}: 'token' must be a string, got {_kind(file_token)}")
    token = file_token if file_token is not None else token
    try:
        parse_endpoint(endpoint)
        check_token(token)
        require_token_beyond_loopback([endpoint], token)
    except EndpointError as error:
        raise LaunchError(f"{source}: {error}") from None
    stop_timeout = document.get("stop_timeout", 5.0)
    if (
        isinstance(stop_timeout, bool)
        or not isinstance(stop_timeout, int | float)
        or not (math.isfinite(stop_timeout) and stop_timeout > 0)
    ):
        raise LaunchError(f"{source}: 'stop_timeout' must be a number of seconds > 0")
    backoff_doc = document.get("backoff", {})
    if not isinstance(backoff_doc, dict):
        raise LaunchError(f"{source}: 'backoff' must be a mapping of {list(_BACKOFF_KEYS)}")
    _unknown(backoff_doc, _BACKOFF_KEYS, f"{source}: backoff")
    try:
        backoff = Backoff(**backoff_doc)
    except LaunchError as error:
        raise LaunchError(f"{source}: {error}") from None
    nodes = document.get("nodes")
    if not isinstance(nodes, list) or not nodes:
        raise LaunchError(f"{source}: 'nodes' must be a non-empty list of nodes")
    specs: list[NodeSpec] = []
    seen: set[str] = set()
    for index, raw in enumerate(nodes):
        spec = _node(raw, index, source, endpoint)
        if spec.name in seen:
            raise LaunchError(f"{source}: two nodes are named {spec.name!r}; names must differ")
        seen.add(spec.name)
        specs.append(spec)
    return LaunchSpec(
        nodes=tuple(specs),
        endpoint=endpoint,
        token=token,
        stop_timeout=float(stop_timeout),
        backoff=backoff,
        source=source,
    )


def _kind(value: Any) -> str:
    return "nothing" if value is None else type(value).__name__


def _unknown(mapping: dict[Any, Any], allowed: Sequence[str], where: str) -> None:
    unknown = sorted(str(key) for key in mapping if key not in allowed)
    if unknown:
        raise LaunchError(f"{where}: unknown key(s) {unknown}; expected some of {list(allowed)}")


def _strings(value: Any, where: str) -> list[str]:
    if not isinstance(value, list):
        raise LaunchError(f"{where} must be a list of strings, got {_kind(value)}")
    out = []
    for item in value:
        if isinstance(item, bool) or not isinstance(item, str | int | float):
            raise LaunchError(f"{where} must be a list of strings, got an item {item!r}")
        out.append(str(item))
    return out


def _node(raw: Any, index: int, source: str, endpoint: str) -> NodeSpec:
    where = f"{source}: nodes[{index}]"
    if not isinstance(raw, dict):
        raise LaunchError(f"{where}: expected a mapping with 'name' and 'kind' or 'command'")
    name = raw.get("name")
    if not isinstance(name, str) or not _NAME.match(name):
        raise LaunchError(
            f"{where}: 'name' must be 1-64 letters, digits, '_', '.' or '-', got {name!r}"
        )
    where = f"{source}: node {name!r}"
    _unknown(raw, _NODE_KEYS, where)
    restart_raw = raw.get("restart", Restart.ON_FAILURE.value)
    try:
        restart = Restart(restart_raw)
    except ValueError:
        raise LaunchError(
            f"{where}: 'restart' must be one of {[r.value for r in Restart]}, got {restart_raw!r}"
        ) from None
    max_restarts = raw.get("max_restarts")
    if max_restarts is not None and (
        isinstance(max_restarts, bool) or not isinstance(max_restarts, int) or max_restarts < 0
    ):
        raise LaunchError(
            f"{where}: 'max_restarts' must be a whole number >= 0 (or left out: no limit), "
            f"got {max_restarts!r}"
        )
    env_raw = raw.get("env", {})
    if not isinstance(env_raw, dict):
        raise LaunchError(f"{where}: 'env' must be a mapping of names to values")
    env: dict[str, str] = {}
    for key, value in env_raw.items():
        if not isinstance(key, str) or not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", key):
            raise LaunchError(f"{where}: env name {key!r} is not a valid variable name")
        if isinstance(value, bool) or not isinstance(value, str | int | float):
            raise LaunchError(f"{where}: env {key} must be a string or number, got {value!r}")
        env[key] = str(value)
    has_kind, has_command = "kind" in raw, "command" in raw
    if has_kind == has_command:
        raise LaunchError(f"{where}: give either 'kind' (with 'args') or 'command', not both")
    if has_command:
        if "args" in raw:
            raise LaunchError(f"{where}: 'args' go with 'kind'; put them in 'command'")
        command = _strings(raw["command"], f"{where}: 'command'")
        if not command:
            raise LaunchError(f"{where}: 'command' must not be empty")
        argv = resolve_command(command, where)
        return NodeSpec(name, argv, restart, env, max_restarts=max_restarts)
    kind = raw["kind"]
    args = _strings(raw.get("args", []), f"{where}: 'args'")
    argv = kind_command(kind, args, endpoint, where)
    return NodeSpec(name, argv, restart, env, str(kind), max_restarts)


def resolve_command(command: Sequence[str], where: str = "command") -> tuple[str, ...]:
    """``command`` as run: ``cobench ...`` and ``python ...`` use this interpreter."""
    head, rest = command[0], list(command[1:])
    if head == "cobench":
        return (sys.executable, "-m", "cobench", *rest)
    if head in ("python", "python3"):
        return (sys.executable, *rest)
    if os.sep not in head and shutil.which(head) is None:
        raise LaunchError(f"{where}: no program {head!r} on the PATH")
    if os.sep in head and not os.access(head, os.X_OK):
        raise LaunchError(f"{where}: {head!r} is not an executable file")
    return (head, *rest)


class _Refusal(Exception):
    pass


class _CheckingParser(argparse.ArgumentParser):
    """Raises instead of printing usage and exiting: a launch file's errors are reported
    together with the node they belong to."""

    def error(self, message: str) -> Any:
        raise _Refusal(message)

    def exit(self, status: int = 0, message: str | None = None) -> Any:
        raise _Refusal(message or "asked for help")


def kind_command(
    kind: Any, args: Sequence[str], endpoint: str, where: str = "node"
) -> tuple[str, ...]:
    """The command line of a ``kind`` node, its arguments checked; it joins through
    ``endpoint`` and listens on an ephemeral port of its host unless ``args`` say where."""
    from cobench.runtime.nodes.commands import KINDS, build_parser

    if kind not in KINDS:
        raise LaunchError(f"{where}: unknown kind {kind!r}; the kinds are {list(KINDS)}")
    args = list(args)
    try:
        build_parser(_CheckingParser).parse_args([kind, *args])
    except _Refusal as error:
        raise LaunchError(f"{where}: bad args for kind {kind}: {error}") from None
    told = any(a.split("=", 1)[0] in ("--listen", "--connect") for a in args)
    if not told:
        protocol, address = parse_endpoint(endpoint)
        host = address.rsplit(":", 1)[0] if ":" in address else address
        args += ["--listen", f"{protocol}/{host}:0", "--connect", endpoint]
    return (sys.executable, "-m", NODE_MODULE, kind, *args)


# -- supervising ------------------------------------------------------------------------------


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
        and the last exit code (``None`` while running or never started)."""
        return [
            {
                "name": child.spec.name,
                "kind": child.spec.kind,
                "pid": child.pids[-1] if child.pids else None,
                "pids": list(child.pids),
                "restarts": child.restarts,
                "exit": child.last_code,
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


# -- the command ------------------------------------------------------------------------------


def add_parser(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``launch`` on the ``cobench`` parser."""
    parser = commands.add_parser(
        "launch",
        help="start, supervise and stop a set of nodes (a launch file)",
        description=(__doc__ or "").split("\n\n", 1)[-1].rsplit("\n\nWithout", 1)[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    configure(parser)


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``launch``."""
    parser.add_argument("file", help="a launch file, or the name of a shipped one (workbench)")
    parser.add_argument(
        "--token",
        default=os.environ.get("COBENCH_TOKEN"),
        help="the bus's token when the file names none (default: $COBENCH_TOKEN)",
    )
    parser.add_argument(
        "--check", action="store_true", help="check the file, print the commands, start nothing"
    )
    parser.set_defaults(handler=run_launch)


def run_launch(args: argparse.Namespace) -> int:
    """Check the file, then run its nodes until SIGINT or SIGTERM: the exit code."""
    try:
        spec = load_launch(args.file, token=args.token)
    except LaunchError as error:
        print(f"cobench launch: {error}", file=sys.stderr)
        return 2
    if args.check:
        for node in spec.nodes:
            print(f"{node.name} ({node.restart.value}): {' '.join(node.argv)}")
        return 0
    supervisor = Supervisor(spec)
    with stop_on_signals(also=supervisor.stop):
        return supervisor.run()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m cobench.runtime.launch FILE``."""
    parser = argparse.ArgumentParser(prog="cobench launch", description="Run a launch file.")
    configure(parser)
    args = parser.parse_args(argv)
    return int(args.handler(args))


if __name__ == "__main__":
    sys.exit(main())
