"""What the planner reads from a task tree snapshot: roles, their skill leaves, statuses.

A snapshot is the dict of :meth:`cobench.tasks.TaskTree.snapshot` (``{"version", "task",
"root": {id, name, kind, [skill], status, owner, preconditions, children}}``). It is
self-describing, so the planner needs no task definition: :func:`read_task_view` walks it
once, checks the structure the planner relies on and indexes it. It does not re-check every
task tree rule (the manager guarantees those); it refuses what would make a decision
meaningless: missing or mistyped fields, unknown kinds or statuses, duplicate ids, skills
with children, composites without, preconditions naming no node.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from cobench.planning.errors import ObservationError
from cobench.tasks.model import Kind, Status

_KINDS: dict[object, Kind] = {k.value: k for k in Kind}
_STATUSES: dict[object, Status] = {s.value: s for s in Status}


@dataclass(frozen=True, slots=True)
class SkillLeaf:
    """A skill node of the tree.

    Attributes:
        id: node id (unique in the task).
        skill: name of the skill it runs (several nodes may run the same skill).
        role: id of the role (root child) it belongs to.
        status: its status in the snapshot.
        required: ids that must be done before it may start: its own effective preconditions
            and those of its ancestors (:meth:`cobench.tasks.TaskDefinition.required`).
    """

    id: str
    skill: str
    role: str
    status: Status
    required: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class RoleView:
    """A role (a branch under the root) as the planner sees it.

    Attributes:
        id: node id of the role.
        status: the role node's status.
        leaves: its skill leaves in tree order (pre-order).
        owners: every agent owning an unfinished node of the role's subtree (a claim covers
            whole unfinished subtrees, so normally zero or one).
    """

    id: str
    status: Status
    leaves: tuple[SkillLeaf, ...]
    owners: frozenset[str]

    @property
    def done(self) -> bool:
        """True when the role is finished."""
        return self.status is Status.DONE

    def next_skills(self, count: int) -> tuple[SkillLeaf, ...]:
        """The first ``count`` unfinished skill leaves, in tree order."""
        found: list[SkillLeaf] = []
        for leaf in self.leaves:
            if leaf.status is not Status.DONE:
                found.append(leaf)
                if len(found) == count:
                    break
        return tuple(found)


@dataclass(frozen=True, slots=True)
class TaskView:
    """The indexed snapshot: roles in tree order, skill leaves by id, status by node id."""

    task: str
    version: int
    roles: tuple[RoleView, ...]
    leaves: Mapping[str, SkillLeaf]
    status: Mapping[str, Status]

    @property
    def skill_names(self) -> frozenset[str]:
        """Names of the skills that the task's leaves run."""
        return frozenset(leaf.skill for leaf in self.leaves.values())

    def role(self, role_id: str) -> RoleView:
        """The role ``role_id`` (``KeyError`` if it is not a role of the task)."""
        for role in self.roles:
            if role.id == role_id:
                return role
        raise KeyError(role_id)

    def ready(self, leaf: SkillLeaf) -> bool:
        """True when everything ``leaf`` requires is done, so it may start."""
        return all(self.status[node] is Status.DONE for node in leaf.required)

    def pending(self, leaf: SkillLeaf) -> tuple[str, ...]:
        """What ``leaf`` still waits for (empty when it is ready)."""
        return tuple(node for node in leaf.required if self.status[node] is not Status.DONE)


def _fail(message: str) -> ObservationError:
    return ObservationError(f"snapshot: {message}")


def _position(index: int, parent: str | None) -> str:
    return "root" if parent is None else f"child {index} of {parent!r}"


@dataclass(slots=True)
class _Node:
    """One checked node during the walk."""

    id: str
    kind: Kind
    status: Status
    owner: str | None
    skill: str | None
    preconditions: tuple[str, ...]
    children: Sequence[Any]


def _check_node(raw: object, index: int, parent: str | None) -> _Node:
    """Check one node's own fields (not its children); ``index`` and ``parent`` say where it
    is, for messages."""
    if not isinstance(raw, Mapping):
        where = _position(index, parent)
        raise _fail(f"{where}: expected a node mapping, got {type(raw).__name__}")
    node_id = raw.get("id")
    if not isinstance(node_id, str) or not node_id:
        where = _position(index, parent)
        raise _fail(f"{where}: 'id' must be a non-empty string, got {node_id!r}")
    where = node_id
    kind = _KINDS.get(raw.get("kind"))
    if kind is None:
        raise _fail(
            f"node {where!r}: 'kind' is {raw.get('kind')!r}, expected one of {list(_KINDS)}"
        )
    status = _STATUSES.get(raw.get("status"))
    if status is None:
        raise _fail(
            f"node {where!r}: 'status' is {raw.get('status')!r}, expected one of {list(_STATUSES)}"
        )
    owner = raw.get("owner")
    if owner is not None and (not isinstance(owner, str) or not owner.strip()):
        raise _fail(f"node {where!r}: 'owner' must be null or a non-empty string, got {owner!r}")
    pre = raw.get("preconditions", [])
    if not isinstance(pre, list | tuple) or not all(isinstance(p, str) for p in pre):
        raise _fail(f"node {where!r}: 'preconditions' must be a list of node ids, got {pre!r}")
    children = raw.get("children", [])
    if not isinstance(children, list | tuple):
        raise _fail(f"node {where!r}: 'children' must be a list of nodes, got {children!r}")
    skill = raw.get("skill")
    if kind is Kind.SKILL:
        if not isinstance(skill, str) or not skill:
            raise _fail(
                f"node {where!r}: a skill node needs 'skill' (a non-empty string), got {skill!r}"
            )
        if children:
            raise _fail(
                f"node {where!r}: a skill node is a leaf, but it has {len(children)} child(ren)"
            )
    elif not children:
        raise _fail(f"node {where!r}: a {kind.value} node needs at least one child")
    return _Node(node_id, kind, status, owner, skill, tuple(pre), children)


def read_task_view(snapshot: object) -> TaskView:
    """Check and index ``snapshot``; raise :class:`ObservationError` saying what is wrong."""
    if not isinstance(snapshot, Mapping):
        raise _fail(f"expected a mapping, got {type(snapshot).__name__}")
    missing = [key for key in ("version", "task", "root") if key not in snapshot]
    if missing:
        raise _fail(f"missing key(s) {missing}: expected 'version', 'task' and 'root'")
    version = snapshot["version"]
    if isinstance(version, bool) or not isinstance(version, int) or version < 0:
        raise _fail(f"'version' must be an int >= 0, got {version!r}")
    task = snapshot["task"]
    if not isinstance(task, str):
        raise _fail(f"'task' must be a string, got {task!r}")
    root = _check_node(snapshot["root"], 0, None)
    if root.kind is Kind.SKILL:
        raise _fail(
            f"the root {root.id!r} is a skill; it must be a composite whose children are roles"
        )
    status: dict[str, Status] = {root.id: root.status}
    preconditions: list[tuple[str, tuple[str, ...]]] = [(root.id, root.preconditions)]
    roles = [
        _read_role(raw, index, root, status, preconditions)
        for index, raw in enumerate(root.children)
    ]
    for node_id, pre in preconditions:
        unknown = [p for p in pre if p not in status]
        if unknown:
            raise _fail(f"node {node_id!r}: preconditions {unknown} name no node of the tree")
    leaves = {leaf.id: leaf for role in roles for leaf in role.leaves}
    return TaskView(
        task=task,
        version=version,
        roles=tuple(roles),
        leaves=MappingProxyType(leaves),
        status=MappingProxyType(status),
    )


def _read_role(
    raw: object,
    index: int,
    root: _Node,
    status: dict[str, Status],
    preconditions: list[tuple[str, tuple[str, ...]]],
) -> RoleView:
    """Walk one role's subtree (iteratively: generated trees may be deep)."""
    top = _check_node(raw, index, root.id)
    role_id = top.id
    inherited = root.preconditions
    leaves: list[SkillLeaf] = []
    owners: set[str] = set()
    stack: list[tuple[_Node, tuple[str, ...]]] = [(top, inherited)]
    while stack:
        node, above = stack.pop()
        if node.id in status:
            raise _fail(f"node id {node.id!r} appears more than once")
        status[node.id] = node.status
        preconditions.append((node.id, node.preconditions))
        if node.owner is not None and node.status is not Status.DONE:
            owners.add(node.owner)
        required = tuple(dict.fromkeys((*node.preconditions, *above)))
        if node.kind is Kind.SKILL:
            assert node.skill is not None  # checked by _check_node
            leaves.append(SkillLeaf(node.id, node.skill, role_id, node.status, required))
            continue
        children = [_check_node(child, i, node.id) for i, child in enumerate(node.children)]
        stack.extend((child, required) for child in reversed(children))
    view = RoleView(role_id, top.status, tuple(leaves), frozenset(owners))
    if not view.done and leaves and all(leaf.status is Status.DONE for leaf in leaves):
        raise _fail(
            f"role {role_id!r} is {top.status} but all its skills are done; the task tree "
            "manager completes a composite with its last child"
        )
    return view
