"""Reading task definitions from dicts, YAML text, JSON text and files (format:
``docs/task-format.md``).

Parsing checks the *shape* of the document (mappings, lists, strings, known keys) and says
where a bad entry is; :class:`NodeSpec` and :class:`TaskDefinition` check the rules.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import yaml

from cobench.tasks.definition import TaskDefinition
from cobench.tasks.errors import TaskDefinitionError
from cobench.tasks.model import Kind, NodeSpec

Format = Literal["yaml", "json"]
"""Text formats a definition can be written in (YAML is a superset of JSON)."""

SUFFIXES: Mapping[str, Format] = {".yaml": "yaml", ".yml": "yaml", ".json": "json"}
"""File suffixes :func:`load_definition` understands."""

MAX_DEPTH = 32
"""Most levels of nodes in a task (the shipped tasks have three or four)."""

MAX_NODES = 10_000
"""Most nodes in a task, counted as written: a YAML alias repeats a whole subtree, so a few
lines of anchors could otherwise stand for millions of nodes."""

TASK_KEYS = ("name", "description", "root")
NODE_KEYS = ("id", "name", "kind", "skill", "preconditions", "children")
_KINDS = tuple(k.value for k in Kind)


def parse_definition(data: object, *, source: str | None = None) -> TaskDefinition:
    """Build a validated :class:`TaskDefinition` from a decoded YAML/JSON document."""
    try:
        return _parse_task(data, source, _Budget())
    except TaskDefinitionError as err:
        raise (err.with_source(source) if source and not err.source else err) from None


def parse_text(text: str, fmt: Format, *, source: str | None = None) -> TaskDefinition:
    """Decode YAML or JSON ``text`` and build a validated definition from it."""
    what = "JSON" if fmt == "json" else "YAML"
    try:
        data: object = json.loads(text) if fmt == "json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as err:
        raise TaskDefinitionError(f"not valid {what}: {_one_line(err)}", source=source) from None
    except RecursionError:
        raise TaskDefinitionError(
            f"not readable {what}: nested too deeply to parse (a task nests at most "
            f"{MAX_DEPTH} levels of nodes)",
            source=source,
        ) from None
    except ValueError as err:  # a scalar the loader cannot build: a 5000-digit int, 2020-13-45
        raise TaskDefinitionError(
            f"not readable {what}: a value cannot be read ({_one_line(err)})", source=source
        ) from None
    return parse_definition(data, source=source)


def load_definition(path: str | os.PathLike[str]) -> TaskDefinition:
    """Read a definition file; the suffix (``.yaml``, ``.yml`` or ``.json``) picks the format.

    Raises ``FileNotFoundError`` when there is no such file and :class:`TaskDefinitionError`
    (naming the file) when its content is not a valid definition.
    """
    file = Path(path)
    fmt = SUFFIXES.get(file.suffix.lower())
    if fmt is None:
        raise TaskDefinitionError(
            f"unknown file type {file.suffix!r}: expected one of {sorted(SUFFIXES)}",
            source=str(file),
        )
    try:
        text = file.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise TaskDefinitionError(
            f"not UTF-8 text: byte {err.start} cannot be decoded ({err.reason})", source=str(file)
        ) from None
    except ValueError as err:  # a path with a NUL byte
        raise TaskDefinitionError(f"not a usable path: {err}", source=repr(str(file))) from None
    return parse_text(text, fmt, source=str(file))


def _one_line(err: Exception) -> str:
    """A parser's message on one line (PyYAML's span several, with a caret under the text)."""
    if isinstance(err, yaml.MarkedYAMLError):
        parts = [err.context, err.problem]
        mark = err.problem_mark or err.context_mark
        where = f" at line {mark.line + 1} column {mark.column + 1}" if mark is not None else ""
        text = "; ".join(part for part in parts if part) or type(err).__name__
        return " ".join(f"{text}{where}".split())
    return " ".join(str(err).split()) or type(err).__name__


class _Budget:
    """Nodes parsed so far, against :data:`MAX_NODES`."""

    def __init__(self) -> None:
        self.nodes = 0

    def take(self, where: str) -> None:
        self.nodes += 1
        if self.nodes > MAX_NODES:
            raise TaskDefinitionError(
                f"more than {MAX_NODES} nodes (counting each YAML alias as the subtree it "
                "repeats): a task has at most that many",
                where=where,
            )


def _parse_task(data: object, source: str | None, budget: _Budget) -> TaskDefinition:
    if not isinstance(data, Mapping):
        raise TaskDefinitionError(
            f"a task definition must be a mapping with keys {list(TASK_KEYS)}, "
            f"got {type(data).__name__}"
        )
    _reject_unknown_keys(data, TASK_KEYS, node=None, where="top level")
    if "name" not in data:
        raise TaskDefinitionError("missing 'name': the task needs a name (an id)")
    if data.get("root") is None:
        raise TaskDefinitionError("missing 'root': the task needs a root node")
    description = data.get("description")
    if description is None:
        description = ""
    if not isinstance(description, str):
        raise TaskDefinitionError(f"'description' must be a string, got {description!r}")
    root = _parse_node(data["root"], "root", budget, 1)
    return TaskDefinition(name=data["name"], root=root, description=description, source=source)


def _parse_node(raw: object, where: str, budget: _Budget, depth: int) -> NodeSpec:
    if depth > MAX_DEPTH:
        raise TaskDefinitionError(
            f"nodes nested more than {MAX_DEPTH} levels deep: a task has at most that many",
            where=where,
        )
    budget.take(where)
    if not isinstance(raw, Mapping):
        raise TaskDefinitionError(
            f"a node must be a mapping with at least 'id' and 'kind', got {type(raw).__name__}",
            where=where,
        )
    node_id = raw.get("id")
    if node_id is None:
        raise TaskDefinitionError("missing 'id': every node needs a unique id", where=where)
    label = node_id if isinstance(node_id, str) else repr(node_id)
    try:
        _reject_unknown_keys(raw, NODE_KEYS, node=label, where=where)
        return NodeSpec(
            id=node_id,
            kind=_parse_kind(raw.get("kind")),
            name=_optional_str(raw, "name", default=""),
            skill=_optional_str(raw, "skill", default=None),
            preconditions=tuple(_optional_list(raw, "preconditions")),
            children=tuple(
                _parse_node(child, f"{where}.children[{i}]", budget, depth + 1)
                for i, child in enumerate(_optional_list(raw, "children"))
            ),
        )
    except TaskDefinitionError as err:
        if err.where is not None:  # raised by a child: it already says where
            raise
        raise TaskDefinitionError(err.detail, node=label, where=where) from None


def _parse_kind(raw: object) -> Kind:
    if raw is None:
        raise TaskDefinitionError(f"missing 'kind': expected one of {list(_KINDS)}")
    if not isinstance(raw, str) or raw not in _KINDS:
        raise TaskDefinitionError(f"unknown kind {raw!r}: expected one of {list(_KINDS)}")
    return Kind(raw)


def _optional_str(raw: Mapping[Any, Any], key: str, *, default: str | None) -> Any:
    value = raw.get(key)
    if value is None:
        return default
    if not isinstance(value, str) or not value.strip():
        raise TaskDefinitionError(f"'{key}' must be a non-empty string, got {value!r}")
    return value


def _optional_list(raw: Mapping[Any, Any], key: str) -> list[Any]:
    value = raw.get(key)
    if value is None:
        return []
    if not isinstance(value, list):
        raise TaskDefinitionError(f"'{key}' must be a list, got {type(value).__name__} {value!r}")
    return value


def _reject_unknown_keys(
    raw: Mapping[Any, Any], allowed: tuple[str, ...], *, node: str | None, where: str
) -> None:
    unknown = [key for key in raw if key not in allowed]
    if unknown:
        raise TaskDefinitionError(
            f"unknown key(s) {unknown}: expected only {list(allowed)}", node=node, where=where
        )
