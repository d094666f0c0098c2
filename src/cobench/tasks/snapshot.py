"""Snapshots: the JSON-able picture of a task tree's state, and reading one back safely.

A snapshot carries the static tree (so it is self-describing for UIs and logs) and, per
node, its status and owner. Reading one checks it against the definition and the state
rules, so a corrupt or foreign snapshot is refused instead of producing an impossible tree.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from cobench.tasks.definition import TaskDefinition
from cobench.tasks.errors import SnapshotError
from cobench.tasks.model import Status

T = TypeVar("T")

SNAPSHOT_KEYS = ("version", "task", "root")
_STATUSES = tuple(s.value for s in Status)


@dataclass(frozen=True, slots=True)
class TreeState:
    """The mutable part of a task tree: version, and status and owner per node id."""

    version: int
    status: Mapping[str, Status]
    owner: Mapping[str, str | None]


def render_snapshot(definition: TaskDefinition, state: TreeState) -> dict[str, Any]:
    """``{"version", "task", "root": {id, name, kind, [skill], status, owner, preconditions,
    children}}``, JSON-able."""
    return {
        "version": state.version,
        "task": definition.name,
        "root": _render_node(definition, state, definition.root.id),
    }


def _render_node(definition: TaskDefinition, state: TreeState, node_id: str) -> dict[str, Any]:
    out = _static_node(definition, node_id)
    out["status"] = state.status[node_id].value
    out["owner"] = state.owner[node_id]
    out["children"] = [
        _render_node(definition, state, child.id) for child in definition.node(node_id).children
    ]
    return out


def _static_node(definition: TaskDefinition, node_id: str) -> dict[str, Any]:
    spec = definition.node(node_id)
    out: dict[str, Any] = {"id": spec.id, "name": spec.name, "kind": spec.kind.value}
    if spec.skill is not None:
        out["skill"] = spec.skill
    out["preconditions"] = list(definition.preconditions(node_id))
    return out


def read_snapshot(definition: TaskDefinition, data: object) -> TreeState:
    """Check ``data`` against ``definition`` and the state rules; return the state it holds.

    Raises :class:`SnapshotError` saying what is wrong.
    """
    if not isinstance(data, Mapping):
        raise SnapshotError(f"a snapshot must be a mapping, got {type(data).__name__}")
    if sorted(data) != sorted(SNAPSHOT_KEYS):
        raise SnapshotError(
            f"a snapshot has exactly the keys {list(SNAPSHOT_KEYS)}, got {list(data)}"
        )
    version = data["version"]
    if isinstance(version, bool) or not isinstance(version, int) or version < 0:
        raise SnapshotError(f"'version' must be an int >= 0, got {version!r}")
    if data["task"] != definition.name:
        raise SnapshotError(
            f"snapshot is of task {data['task']!r}, expected task {definition.name!r}"
        )
    status: dict[str, Status] = {}
    owner: dict[str, str | None] = {}
    _read_node(definition, definition.root.id, data["root"], status, owner)
    state = TreeState(version=version, status=status, owner=owner)
    problems = state_problems(definition, state)
    if problems:
        raise SnapshotError("snapshot breaks the task tree rules: " + "; ".join(problems))
    return state


def _read_node(
    definition: TaskDefinition,
    node_id: str,
    raw: object,
    status: dict[str, Status],
    owner: dict[str, str | None],
) -> None:
    if not isinstance(raw, Mapping):
        raise SnapshotError(f"node {node_id!r}: expected a mapping, got {type(raw).__name__}")
    expected = _static_node(definition, node_id)
    for key, value in expected.items():
        if raw.get(key) != value:
            raise SnapshotError(
                f"node {node_id!r}: {key!r} is {raw.get(key)!r}, but the definition says {value!r}"
            )
    allowed = {*expected, "status", "owner", "children"}
    extra = [key for key in raw if key not in allowed]
    if extra:
        raise SnapshotError(f"node {node_id!r}: unknown key(s) {extra}: expected {sorted(allowed)}")
    value = raw.get("status")
    if value not in _STATUSES:
        raise SnapshotError(f"node {node_id!r}: status {value!r} is not one of {list(_STATUSES)}")
    who = raw.get("owner")
    if who is not None and (not isinstance(who, str) or not who.strip()):
        raise SnapshotError(
            f"node {node_id!r}: owner must be null or a non-empty string, got {who!r}"
        )
    status[node_id] = Status(value)
    owner[node_id] = who
    children = raw.get("children")
    child_ids = [child.id for child in definition.node(node_id).children]
    if not isinstance(children, list) or len(children) != len(child_ids):
        raise SnapshotError(
            f"node {node_id!r}: expected 'children' to be a list of {len(child_ids)} node(s) "
            f"{child_ids}, got {children!r}"
        )
    for child_id, child in zip(child_ids, children, strict=True):
        _read_node(definition, child_id, child, status, owner)


def state_problems(definition: TaskDefinition, state: TreeState) -> list[str]:
    """Every way ``state`` breaks the task tree rules (empty when it is a reachable kind of
    state): owners match statuses, claims cover whole unfinished subtrees, composites are done
    exactly when their children are, and nothing is active or done before its
    preconditions."""
    problems: list[str] = []
    for node_id in definition.ids:
        spec = definition.node(node_id)
        st, who = state.status[node_id], state.owner[node_id]
        if st is Status.AVAILABLE and who is not None:
            problems.append(f"{node_id!r} is available but owned by {who!r}")
        if st in (Status.CLAIMED, Status.ACTIVE, Status.FAILED) and who is None:
            problems.append(f"{node_id!r} is {st.value} but has no owner")
        if st is Status.FAILED and spec.is_composite:
            problems.append(f"{node_id!r} is a composite marked failed; only skills fail")
        if spec.is_composite:
            all_done = all(state.status[c.id] is Status.DONE for c in spec.children)
            if all_done != (st is Status.DONE):
                which = "all" if all_done else "not all"
                problems.append(f"{node_id!r} is {st.value} but {which} of its children are done")
        if who is not None and not st.is_finished:
            for sub in definition.subtree(node_id):
                sub_owner = state.owner[sub]
                if not state.status[sub].is_finished and sub_owner != who:
                    problems.append(f"{sub!r} is owned by {sub_owner!r} inside {who!r}'s claim")
        if st in (Status.ACTIVE, Status.DONE):
            missing = [
                p for p in definition.required(node_id) if state.status[p] is not Status.DONE
            ]
            if missing:
                problems.append(f"{node_id!r} is {st.value} before its preconditions {missing}")
    return problems


def snapshot_node(snapshot: Mapping[str, Any], node_id: str) -> Mapping[str, Any]:
    """The entry of node ``node_id`` in a snapshot (``{"version", "task", "root"}``);
    ``KeyError`` if the snapshot has no such node."""
    stack = [snapshot["root"]]
    while stack:
        node = stack.pop()
        if node["id"] == node_id:
            found: Mapping[str, Any] = node
            return found
        stack.extend(node.get("children", ()))
    raise KeyError(f"the snapshot has no node {node_id!r}")


class SnapshotMemo(Generic[T]):
    """What was last made from a snapshot, made again only when a snapshot differs.

    For readers that look at the tree far more often than it changes (a planner deciding 20
    times a second, a person glancing at the tablet). Valid for anything that is a function
    of the snapshot's content alone: the content is compared with a private copy of the last
    snapshot made from (so a caller changing a dict it passed before cannot fool it), and the
    version's type too (``1 == True``, but only an int is a version).
    """

    def __init__(self, make: Callable[[Mapping[str, Any]], T]) -> None:
        self._make = make
        self._last: tuple[Mapping[str, Any], T] | None = None

    def __call__(self, snapshot: Mapping[str, Any]) -> T:
        """``make(snapshot)``, or the last one made if ``snapshot`` is the same."""
        last = self._last
        if last is not None and _same(snapshot, last[0]):
            return last[1]
        made = self._make(snapshot)
        self._last = (copy.deepcopy(snapshot), made)
        return made


def _same(snapshot: Mapping[str, Any], kept: Mapping[str, Any]) -> bool:
    return bool(snapshot == kept) and type(snapshot.get("version")) is type(kept.get("version"))
