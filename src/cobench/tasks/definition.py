"""A validated task definition: the static tree, its indexes and its effective preconditions.

A :class:`TaskDefinition` is immutable and, once built, known to be runnable: ids are unique,
every precondition names a node of the task, and no chain of waits loops back on itself, so
some order of requests always finishes the task.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from cobench.tasks.errors import TaskDefinitionError
from cobench.tasks.model import Kind, NodeSpec, check_id

_Edge = tuple[str, str | None]
"""A wait edge: (node waited for, node whose *explicit* precondition makes it, or None)."""


@dataclass(frozen=True, slots=True)
class TaskDefinition:
    """A task: a named tree of nodes whose root is a composite and whose root children are the
    roles agents claim.

    Attributes:
        name: the task's name (an id, e.g. ``construction``).
        root: the root node; a ``sequence`` or ``parallel``.
        description: free text for people.
        source: where the definition was read from (named in error messages), or ``None``.
    """

    name: str
    root: NodeSpec
    description: str = ""
    source: str | None = field(default=None, compare=False)
    _nodes: MappingProxyType[str, NodeSpec] = field(init=False, repr=False, compare=False)
    _parent: MappingProxyType[str, str | None] = field(init=False, repr=False, compare=False)
    _own: MappingProxyType[str, tuple[str, ...]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        try:
            self._validate()
        except TaskDefinitionError as err:
            raise (err.with_source(self.source) if self.source else err) from None

    # -- validation ---------------------------------------------------------------------

    def _validate(self) -> None:
        check_id(self.name, "task name")
        if not isinstance(self.description, str):
            raise TaskDefinitionError(f"description must be a string, got {self.description!r}")
        if not isinstance(self.root, NodeSpec):
            raise TaskDefinitionError(f"root must be a NodeSpec, got {self.root!r}")
        if not self.root.is_composite:
            raise TaskDefinitionError(
                "the root must be a 'sequence' or 'parallel' node (its children are the roles "
                f"agents claim), got kind {self.root.kind.value!r}",
                node=self.root.id,
            )
        nodes: dict[str, NodeSpec] = {}
        parent: dict[str, str | None] = {}
        for spec, up in _walk(self.root, None):
            if spec.id in nodes:
                raise TaskDefinitionError(
                    "duplicate id: another node already uses it; ids must be unique in a task",
                    node=spec.id,
                )
            nodes[spec.id] = spec
            parent[spec.id] = up
        object.__setattr__(self, "_nodes", MappingProxyType(nodes))
        object.__setattr__(self, "_parent", MappingProxyType(parent))
        self._check_references()
        object.__setattr__(self, "_own", MappingProxyType(self._own_preconditions()))
        self._check_cycles()

    def _check_references(self) -> None:
        for spec in self._nodes.values():
            for pre in spec.preconditions:
                if pre not in self._nodes:
                    raise TaskDefinitionError(
                        f"precondition {pre!r} is not a node of this task: expected one of "
                        f"{sorted(self._nodes)}",
                        node=spec.id,
                    )
                if pre in self.ancestors(spec.id):
                    raise TaskDefinitionError(
                        f"requires its own ancestor {pre!r}, which can only be done after all "
                        "its descendants are: this would deadlock; remove the precondition",
                        node=spec.id,
                    )
                if spec.id in self.ancestors(pre):
                    raise TaskDefinitionError(
                        f"requires its own descendant {pre!r}, which waits for this node's "
                        "preconditions before it can start: this would deadlock (a composite "
                        "already finishes only after its children)",
                        node=spec.id,
                    )

    def _own_preconditions(self) -> dict[str, tuple[str, ...]]:
        own: dict[str, tuple[str, ...]] = {}
        for spec in self._nodes.values():
            implicit: tuple[str, ...] = ()
            up = self._parent[spec.id]
            if up is not None and self._nodes[up].kind is Kind.SEQUENCE:
                siblings = [c.id for c in self._nodes[up].children]
                index = siblings.index(spec.id)
                if index > 0:
                    implicit = (siblings[index - 1],)
            own[spec.id] = tuple(dict.fromkeys(implicit + spec.preconditions))
        return own

    def _wait_edges(self, node_id: str) -> list[_Edge]:
        """Nodes that must be done before ``node_id`` can be done."""
        edges: list[_Edge] = []
        for holder in (node_id, *self.ancestors(node_id)):
            explicit = self._nodes[holder].preconditions
            edges.extend((pre, holder if pre in explicit else None) for pre in self._own[holder])
        edges.extend((child.id, None) for child in self._nodes[node_id].children)
        return edges

    def _check_cycles(self) -> None:
        edges = {node_id: self._wait_edges(node_id) for node_id in self._nodes}
        state: dict[str, int] = {}  # 1: on the current path, 2: known to reach no cycle
        path: list[tuple[str, str | None]] = []  # the edges taken to the node being visited
        # A depth-first search with its own stack: a chain of waits may be as long as the
        # task has nodes, far more than Python's recursion allows.
        for first in self._nodes:
            if first in state:
                continue
            state[first] = 1
            stack = [(first, iter(edges[first]))]
            while stack:
                node_id, todo = stack[-1]
                step = next(todo, None)
                if step is None:
                    state[node_id] = 2
                    stack.pop()
                    if stack:
                        path.pop()
                    continue
                target, declared_by = step
                path.append((node_id, declared_by))
                if state.get(target) == 1:
                    start = next(i for i, (n, _) in enumerate(path) if n == target)
                    _raise_cycle(path[start:])
                if target in state:
                    path.pop()
                else:
                    state[target] = 1
                    stack.append((target, iter(edges[target])))

    # -- queries ------------------------------------------------------------------------

    @property
    def ids(self) -> tuple[str, ...]:
        """All node ids, in pre-order (root first, children in order)."""
        return tuple(self._nodes)

    @property
    def roles(self) -> tuple[str, ...]:
        """Ids of the root's children: the roles agents claim."""
        return tuple(child.id for child in self.root.children)

    def __contains__(self, node_id: object) -> bool:
        return isinstance(node_id, str) and node_id in self._nodes

    def node(self, node_id: str) -> NodeSpec:
        """The spec of ``node_id`` (``KeyError`` if the task has no such node)."""
        try:
            return self._nodes[node_id]
        except KeyError:
            raise KeyError(f"task {self.name!r} has no node {node_id!r}") from None

    def parent(self, node_id: str) -> str | None:
        """Id of the parent of ``node_id``; ``None`` for the root."""
        self.node(node_id)
        return self._parent[node_id]

    def ancestors(self, node_id: str) -> tuple[str, ...]:
        """Ids of the ancestors of ``node_id``, parent first, root last."""
        chain: list[str] = []
        up = self.parent(node_id)
        while up is not None:
            chain.append(up)
            up = self._parent[up]
        return tuple(chain)

    def subtree(self, node_id: str) -> tuple[str, ...]:
        """Ids of ``node_id`` and all its descendants, in pre-order."""
        return tuple(spec.id for spec, _ in _walk(self.node(node_id), None))

    def preconditions(self, node_id: str) -> tuple[str, ...]:
        """The node's own effective preconditions: the previous sibling when the parent is a
        sequence, then the explicit ones."""
        self.node(node_id)
        return self._own[node_id]

    def required(self, node_id: str) -> tuple[str, ...]:
        """Every node that must be done before ``node_id`` may become active or done: its own
        effective preconditions and those of all its ancestors (a node cannot start before the
        composite it belongs to could)."""
        self.node(node_id)
        gathered: dict[str, None] = {}
        for holder in (node_id, *self.ancestors(node_id)):
            gathered.update(dict.fromkeys(self._own[holder]))
        return tuple(gathered)

    def to_dict(self) -> dict[str, Any]:
        """The definition in file form (what :func:`cobench.tasks.parsing.parse_definition`
        reads), JSON-able."""
        out: dict[str, Any] = {"name": self.name}
        if self.description:
            out["description"] = self.description
        out["root"] = _node_to_dict(self.root)
        return out


def _walk(spec: NodeSpec, parent: str | None) -> Iterator[tuple[NodeSpec, str | None]]:
    yield spec, parent
    for child in spec.children:
        yield from _walk(child, spec.id)


def _node_to_dict(spec: NodeSpec) -> dict[str, Any]:
    out: dict[str, Any] = {"id": spec.id, "name": spec.name, "kind": spec.kind.value}
    if spec.skill is not None:
        out["skill"] = spec.skill
    if spec.preconditions:
        out["preconditions"] = list(spec.preconditions)
    if spec.children:
        out["children"] = [_node_to_dict(child) for child in spec.children]
    return out


def _raise_cycle(cycle: list[tuple[str, str | None]]) -> None:
    """Raise for a wait cycle, blaming the node whose explicit precondition closes it."""
    names = [n for n, _ in cycle]
    blamed = next((declared for _, declared in cycle if declared is not None), names[0])
    start = names.index(blamed) if blamed in names else 0
    ordered = names[start:] + names[:start]
    loop = " -> ".join(repr(n) for n in [*ordered, ordered[0]])
    raise TaskDefinitionError(
        f"precondition cycle {loop} ('a -> b': a cannot finish before b is done; a sequence "
        "child waits for its previous sibling, a composite for its children, and every node "
        "for its ancestors' preconditions): these nodes could never start; remove one of the "
        "preconditions",
        node=blamed,
    )
