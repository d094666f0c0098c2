"""The launch file: which nodes to run, how to restart them, where their bus is
(``cobench launch FILE``; the format is in docs/launch.md).

A launch file (YAML) names the nodes: each either a ``cobench node`` ``kind`` with its
``args``, or any ``command``; with its ``restart`` rule, ``max_restarts`` and ``env``; and,
for all of them, the seed ``endpoint`` the nodes join the bus through, its ``token``, the
``stop_timeout`` and the restarts' ``backoff``. :func:`load_launch` reads and checks one,
everything before anything starts (unknown keys, duplicate names, unknown kinds, a kind's
arguments, the token rule), and resolves each node's command line: a :class:`LaunchSpec`
for the :class:`~cobench.runtime.launch.supervisor.Supervisor`.

The kinds and their arguments are the caller's to check (``kinds``: each kind's check of its
arguments), so that the file format knows nothing of the command line that defines them.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from importlib import resources
from pathlib import Path
from typing import Any

from cobench.runtime.endpoints import (
    EndpointError,
    check_token,
    parse_endpoint,
    require_token_beyond_loopback,
)
from cobench.runtime.nodes.serve import DEFAULT_ENDPOINT
from cobench.validation import is_finite_number, shown

KindCheck = Callable[[Sequence[str]], None]
"""Checks a ``kind`` node's ``args``: ``ValueError`` saying what is wrong with them."""

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")  # whole names only: fullmatch
_ENV_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_TOP_KEYS = ("nodes", "endpoint", "token", "stop_timeout", "backoff")
_NODE_KEYS = ("name", "kind", "command", "args", "restart", "max_restarts", "env")
_BACKOFF_KEYS = ("initial", "maximum", "reset_after", "report_after")


def _finite(value: Any) -> bool:
    """A finite number of seconds, not a bool; False for an int too large for a float."""
    try:
        return is_finite_number(value) and math.isfinite(float(value))
    except OverflowError:
        return False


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
                raise LaunchError(f"backoff.{name} must be a number of seconds, got {shown(value)}")
            if not (_finite(value) and value > 0):
                raise LaunchError(f"backoff.{name} must be > 0 s, got {shown(value)}")
        if self.maximum < self.initial:
            raise LaunchError(
                f"backoff.maximum ({self.maximum}) must be at least backoff.initial "
                f"({self.initial})"
            )
        count = self.report_after
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise LaunchError(f"backoff.report_after must be an int >= 1, got {shown(count)}")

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


def load_launch(
    name_or_path: str | os.PathLike[str],
    *,
    kinds: Mapping[str, KindCheck],
    token: str | None = None,
) -> LaunchSpec:
    """Read and check a launch file: a path, or the name of a shipped one (``workbench``).

    ``kinds``: the node kinds a node may name, each with the check of its ``args``. ``token``
    (from ``--token`` or ``$COBENCH_TOKEN``) is used when the file names none.
    """
    import yaml

    path = Path(name_or_path)
    try:
        is_file = path.is_file()
    except (OSError, ValueError):  # a name too long for a path, a NUL byte
        is_file = False
    if is_file:
        try:
            text, source = path.read_text(encoding="utf-8"), str(path)
        except UnicodeDecodeError as error:
            raise LaunchError(
                f"{path}: not UTF-8 text: byte {error.start} cannot be decoded ({error.reason})"
            ) from None
    elif _NAME.fullmatch(str(name_or_path)) and str(name_or_path) in shipped_launch_files():
        entry = resources.files("cobench.data").joinpath("launch", f"{name_or_path}.yaml")
        text, source = entry.read_text(), f"{name_or_path} (shipped)"
    else:
        raise LaunchError(
            f"no launch file at {shown(str(name_or_path))} (shipped ones: "
            f"{', '.join(shipped_launch_files())})"
        )
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise LaunchError(f"{source}: not valid YAML: {_yaml_problem(error)}") from None
    except RecursionError:
        raise LaunchError(f"{source}: not readable YAML: nested too deeply to parse") from None
    except ValueError as error:  # a scalar PyYAML cannot build: a 5000-digit int, 2020-13-45
        raise LaunchError(
            f"{source}: not readable YAML: a value cannot be read ({error})"
        ) from None
    return parse_launch(document, kinds=kinds, source=source, token=token)


def parse_launch(
    document: Any,
    *,
    kinds: Mapping[str, KindCheck],
    source: str = "<launch>",
    token: str | None = None,
) -> LaunchSpec:
    """Check a launch document (the parsed YAML) and resolve its commands; ``kinds`` as for
    :func:`load_launch`."""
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
    if not (_finite(stop_timeout) and stop_timeout > 0):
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
        spec = _node(raw, index, source, endpoint, kinds)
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


def _yaml_problem(error: Exception) -> str:
    """PyYAML's message on one line, with where in the file (its own spans several)."""
    import yaml

    if isinstance(error, yaml.MarkedYAMLError):
        text = "; ".join(part for part in (error.context, error.problem) if part)
        mark = error.problem_mark or error.context_mark
        if mark is not None:
            text += f" at line {mark.line + 1} column {mark.column + 1}"
    else:
        text = str(error)
    return " ".join(text.split()) or type(error).__name__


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
            raise LaunchError(f"{where} must be a list of strings, got an item {shown(item)}")
        out.append(_text(item, where))
    return out


def _text(item: str | int | float, where: str) -> str:
    """A string, or a number written as one; a string with a NUL byte cannot be an argument
    or a variable's value, and an int of thousands of digits is not written out."""
    try:
        text = str(item)
    except ValueError:  # more digits than Python writes out
        raise LaunchError(f"{where}: {shown(item)} is too long to be an argument") from None
    if "\x00" in text:
        raise LaunchError(f"{where}: {shown(text)} holds a NUL byte")
    return text


def _node(
    raw: Any, index: int, source: str, endpoint: str, kinds: Mapping[str, KindCheck]
) -> NodeSpec:
    where = f"{source}: nodes[{index}]"
    if not isinstance(raw, dict):
        raise LaunchError(f"{where}: expected a mapping with 'name' and 'kind' or 'command'")
    name = raw.get("name")
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise LaunchError(
            f"{where}: 'name' must be 1-64 letters, digits, '_', '.' or '-', got {shown(name)}"
        )
    where = f"{source}: node {name!r}"
    _unknown(raw, _NODE_KEYS, where)
    restart_raw = raw.get("restart", Restart.ON_FAILURE.value)
    try:
        restart = Restart(restart_raw)
    except (ValueError, TypeError):  # not a value, or unhashable
        raise LaunchError(
            f"{where}: 'restart' must be one of {[r.value for r in Restart]}, got "
            f"{shown(restart_raw)}"
        ) from None
    max_restarts = raw.get("max_restarts")
    if max_restarts is not None and (
        isinstance(max_restarts, bool) or not isinstance(max_restarts, int) or max_restarts < 0
    ):
        raise LaunchError(
            f"{where}: 'max_restarts' must be a whole number >= 0 (or left out: no limit), "
            f"got {shown(max_restarts)}"
        )
    env_raw = raw.get("env", {})
    if not isinstance(env_raw, dict):
        raise LaunchError(f"{where}: 'env' must be a mapping of names to values")
    env: dict[str, str] = {}
    for key, value in env_raw.items():
        if not isinstance(key, str) or not _ENV_NAME.fullmatch(key):
            raise LaunchError(f"{where}: env name {shown(key)} is not a valid variable name")
        if isinstance(value, bool) or not isinstance(value, str | int | float):
            raise LaunchError(f"{where}: env {key} must be a string or number, got {shown(value)}")
        env[key] = _text(value, f"{where}: env {key}")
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
    if not isinstance(kind, str) or kind not in kinds:
        raise LaunchError(f"{where}: unknown kind {shown(kind)}; the kinds are {list(kinds)}")
    try:
        kinds[kind](args)
    except ValueError as error:
        reason = " ".join(str(error).split())
        raise LaunchError(f"{where}: bad args for kind {kind}: {reason}") from None
    argv = kind_command(kind, args, endpoint)
    return NodeSpec(name, argv, restart, env, kind, max_restarts)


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


def kind_command(kind: str, args: Sequence[str], endpoint: str) -> tuple[str, ...]:
    """The command line of a ``kind`` node (``cobench node KIND ARGS``, with this interpreter):
    it joins through ``endpoint`` and listens on an ephemeral port of its host unless
    ``args`` say where. Neither the kind nor its arguments are checked here."""
    args = list(args)
    told = any(a.split("=", 1)[0] in ("--listen", "--connect") for a in args)
    if not told:
        protocol, address = parse_endpoint(endpoint)
        host = address.rsplit(":", 1)[0] if ":" in address else address
        args += ["--listen", f"{protocol}/{host}:0", "--connect", endpoint]
    return resolve_command(["cobench", "node", kind, *args])
