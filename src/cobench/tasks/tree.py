"""The task tree: who owns which node, how far each node is, and the rules for changing it.

:class:`TaskTree` is the state machine that a task tree manager wraps. It is pure: no clock,
no I/O after loading, no global state. Every request either is accepted, changes the tree,
bumps :attr:`TaskTree.version` by exactly one and returns a :class:`Change`; or is refused
with a :class:`TaskTreeError` and changes nothing. Replaying the accepted requests, in order,
on a fresh tree rebuilds the same state.

Checks run in this order, so the reason given for a refusal is predictable: the request
(agent id, op) -> the node exists -> the node is not done -> ownership -> status -> preconditions.
"""

from __future__ import annotations

import os
from typing import Any, TypeGuard

from cobench.tasks.definition import TaskDefinition
from cobench.tasks.errors import (
    AlreadyClaimedError,
    InvalidRequestError,
    InvalidTransitionError,
    NotOwnerError,
    PreconditionError,
    TaskTreeError,
    UnknownNodeError,
)
from cobench.tasks.model import Change, NodeState, Op, Status
from cobench.tasks.parsing import load_definition, parse_definition
from cobench.tasks.snapshot import TreeState, read_snapshot, render_snapshot

_Update = dict[str, tuple[Status, str | None]]
_OPS = tuple(op.value for op in Op)


MAX_AGENT_ID = 128
"""Longest agent id accepted (the same limit the task tree manager's messages enforce)."""


def is_agent_id(agent: object) -> TypeGuard[str]:
    """A usable agent id: 1 to 128 characters, not all blank, no control characters (which
    could forge lines or escape sequences in logs and terminal views)."""
    return (
        isinstance(agent, str)
        and bool(agent.strip())
        and len(agent) <= MAX_AGENT_ID
        and agent.isprintable()
    )


class TaskTree:
    """Status and owner of every node of a task, changed only through the five requests.

    A new tree has every node ``available`` and unowned, at version 0.
    """

    def __init__(self, definition: TaskDefinition) -> None:
        if not isinstance(definition, TaskDefinition):
            raise TypeError(f"expected a TaskDefinition, got {type(definition).__name__}")
        self._definition = definition
        self._status: dict[str, Status] = dict.fromkeys(definition.ids, Status.AVAILABLE)
        self._owner: dict[str, str | None] = dict.fromkeys(definition.ids)
        self._version = 0

    # -- construction -------------------------------------------------------------------

    @classmethod
    def from_dict(cls, data: object, *, source: str | None = None) -> TaskTree:
        """A fresh tree from a decoded definition document (see ``docs/task-format.md``)."""
        return cls(parse_definition(data, source=source))

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> TaskTree:
        """A fresh tree from a ``.yaml``, ``.yml`` or ``.json`` definition file."""
        return cls(load_definition(path))

    @classmethod
    def from_snapshot(cls, definition: TaskDefinition, snapshot: object) -> TaskTree:
        """A tree of ``definition`` in the state recorded by ``snapshot`` (validated)."""
        tree = cls(definition)
        tree.restore(snapshot)
        return tree

    def restore(self, snapshot: object) -> None:
        """Replace the whole state (statuses, owners, version) by that of ``snapshot``.

        Raises :class:`SnapshotError` if the snapshot is not a valid state of this tree's
        definition; the tree is then unchanged.
        """
        state = read_snapshot(self._definition, snapshot)
        self._status = dict(state.status)
        self._owner = dict(state.owner)
        self._version = state.version

    # -- queries ------------------------------------------------------------------------

    @property
    def definition(self) -> TaskDefinition:
        """The (immutable) task definition."""
        return self._definition

    @property
    def name(self) -> str:
        """The task's name."""
        return self._definition.name

    @property
    def version(self) -> int:
        """Number of accepted changes since the tree was fresh (0 when fresh)."""
        return self._version

    def status(self, node: str) -> Status:
        """Status of ``node``."""
        return self._status[self._known("status", node, None)]

    def owner(self, node: str) -> str | None:
        """Owner of ``node``: the agent holding it, or for a done node the agent that held it
        when it was finished (history, not a claim); ``None`` if unowned."""
        return self._owner[self._known("owner", node, None)]

    def ready(self, node: str) -> bool:
        """True when every node ``node`` requires (see
        :meth:`TaskDefinition.required`) is done."""
        return not self._missing(self._known("ready", node, None))

    def available_roles(self) -> tuple[str, ...]:
        """Ids of the roles (root children) that are not done and have no owned unfinished
        node in their subtree: the roles an agent may claim whole."""
        return tuple(
            role
            for role in self._definition.roles
            if self._status[role] is not Status.DONE and not self._claimed_in(role)
        )

    def snapshot(self) -> dict[str, Any]:
        """JSON-able picture of the tree: ``{"version", "task", "root": {...}}``.

        Each node is ``{"id", "name", "kind", "skill" (skills only), "preconditions" (own
        effective ones), "status", "owner", "children": [...]}``.
        """
        state = TreeState(version=self._version, status=self._status, owner=self._owner)
        return render_snapshot(self._definition, state)

    # -- requests -----------------------------------------------------------------------

    def apply(self, op: str, node: str, agent: str) -> Change:
        """Dispatch a request by op name (``claim``, ``release``, ``start``, ``complete``,
        ``fail``): the form in which a manager receives and replays requests."""
        if not isinstance(op, str) or op not in _OPS:
            raise InvalidRequestError(
                f"unknown op {op!r}: expected one of {list(_OPS)}",
                op=str(op),
                node=node,
                agent=agent,
            )
        handler = {
            Op.CLAIM: self.claim,
            Op.RELEASE: self.release,
            Op.START: self.start,
            Op.COMPLETE: self.complete,
            Op.FAIL: self.fail,
        }[Op(op)]
        return handler(node, agent)

    def claim(self, node: str, agent: str) -> Change:
        """Take ``node`` and all its unfinished descendants for ``agent``, atomically.

        Allowed when none of them is owned. Unfinished nodes become ``claimed``; done ones
        stay as they are. Preconditions are not checked: claiming does not wait for them.
        """
        node = self._check_request(Op.CLAIM, node, agent)
        if self._owner[node] == agent:
            raise self._refuse(
                InvalidTransitionError,
                Op.CLAIM,
                node,
                agent,
                "you already own it and all its unfinished descendants; "
                "claim another node or release this one",
            )
        held = self._claimed_in(node)
        if held:
            holder = self._owner[held[0]]
            hint = "release it first" if holder == agent else "pick an unowned node"
            raise self._refuse(
                AlreadyClaimedError,
                Op.CLAIM,
                node,
                agent,
                f"{held[0]!r} is already claimed by {holder!r}; a claim needs the node and all "
                f"its unfinished descendants unowned ({hint})",
            )
        updates: _Update = {
            n: (Status.CLAIMED, agent)
            for n in self._definition.subtree(node)
            if self._unfinished(n)
        }
        return self._commit(Op.CLAIM, node, agent, updates)

    def release(self, node: str, agent: str) -> Change:
        """Give back ``agent``'s claim on ``node``: its unfinished nodes return to the pool
        (``available``, unowned); finished work stays done.

        Only the top of a claim can be released: a node held through a claim on an ancestor
        is released with that ancestor.
        """
        node = self._check_request(Op.RELEASE, node, agent)
        self._check_owner(Op.RELEASE, node, agent)
        top = self._claim_top(node)
        if top != node:
            raise self._refuse(
                InvalidTransitionError,
                Op.RELEASE,
                node,
                agent,
                f"you hold it through your claim on {top!r}; release {top!r} instead",
            )
        updates: _Update = {
            n: (Status.AVAILABLE, None)
            for n in self._definition.subtree(node)
            if self._unfinished(n)
        }
        return self._commit(Op.RELEASE, node, agent, updates)

    def start(self, node: str, agent: str) -> Change:
        """Begin work on ``node``: ``claimed`` (or ``failed``, to retry) -> ``active``.

        Only the owner, only when every required node is done. Ancestors that are
        ``claimed`` become ``active`` too.
        """
        node = self._check_request(Op.START, node, agent)
        self._check_owner(Op.START, node, agent)
        status = self._status[node]
        if status not in (Status.CLAIMED, Status.FAILED):
            raise self._refuse(
                InvalidTransitionError,
                Op.START,
                node,
                agent,
                f"it is {status.value}; only a claimed (or failed, to retry) node can start",
            )
        self._check_preconditions(Op.START, node, agent)
        updates: _Update = {node: (Status.ACTIVE, agent)}
        for up in self._definition.ancestors(node):
            if self._status[up] is Status.CLAIMED:
                updates[up] = (Status.ACTIVE, self._owner[up])
        return self._commit(Op.START, node, agent, updates)

    def complete(self, node: str, agent: str) -> Change:
        """Report ``node`` done: ``claimed`` or ``active`` -> ``done``.

        Only the owner, only when every required node is done; a composite only when all its
        children are done. Each composite whose last unfinished child this finishes becomes
        done in the same change (and so on up the tree).
        """
        node = self._check_request(Op.COMPLETE, node, agent)
        self._check_owner(Op.COMPLETE, node, agent)
        status = self._status[node]
        if status not in (Status.CLAIMED, Status.ACTIVE):
            raise self._refuse(
                InvalidTransitionError,
                Op.COMPLETE,
                node,
                agent,
                f"it is {status.value}; only a claimed or active node can complete "
                "(start a failed one again to retry)",
            )
        pending = [c.id for c in self._definition.node(node).children if self._unfinished(c.id)]
        if pending:
            raise self._refuse(
                InvalidTransitionError,
                Op.COMPLETE,
                node,
                agent,
                f"its children {pending} are not done; a composite is done when all its "
                "children are (it then completes by itself)",
            )
        self._check_preconditions(Op.COMPLETE, node, agent)
        updates: _Update = {node: (Status.DONE, agent)}
        for up in self._definition.ancestors(node):
            children = self._definition.node(up).children
            if not all(c.id in updates or not self._unfinished(c.id) for c in children):
                break
            updates[up] = (Status.DONE, self._owner[up])
        return self._commit(Op.COMPLETE, node, agent, updates)

    def fail(self, node: str, agent: str) -> Change:
        """Report the skill ``node`` failed: ``claimed`` or ``active`` -> ``failed``.

        Only the owner, only skills. Ancestors are unchanged; the owner may start the skill
        again or release its claim.
        """
        node = self._check_request(Op.FAIL, node, agent)
        self._check_owner(Op.FAIL, node, agent)
        if self._definition.node(node).is_composite:
            raise self._refuse(
                InvalidTransitionError,
                Op.FAIL,
                node,
                agent,
                "only skill nodes can fail; release a composite to give it up",
            )
        if self._status[node] is Status.FAILED:
            raise self._refuse(InvalidTransitionError, Op.FAIL, node, agent, "it already failed")
        return self._commit(Op.FAIL, node, agent, {node: (Status.FAILED, agent)})

    # -- helpers ------------------------------------------------------------------------

    def _unfinished(self, node: str) -> bool:
        return self._status[node] is not Status.DONE

    def _claimed_in(self, node: str) -> list[str]:
        """Unfinished nodes of ``node``'s subtree that have an owner."""
        return [
            n
            for n in self._definition.subtree(node)
            if self._unfinished(n) and self._owner[n] is not None
        ]

    def _claim_top(self, node: str) -> str:
        """The highest unfinished ancestor-or-self with the same owner as ``node``."""
        top = node
        for up in self._definition.ancestors(node):
            if not self._unfinished(up) or self._owner[up] != self._owner[node]:
                break
            top = up
        return top

    def _missing(self, node: str) -> list[str]:
        return [p for p in self._definition.required(node) if self._unfinished(p)]

    def _known(self, op: str, node: object, agent: object) -> str:
        if not isinstance(node, str):
            raise InvalidRequestError(
                f"node must be a node id (a string), got {type(node).__name__} {node!r}",
                op=op,
                node=node,
                agent=agent,
            )
        if node not in self._definition:
            raise UnknownNodeError(
                f"task {self.name!r} has no such node; expected one of "
                f"{list(self._definition.ids)}",
                op=op,
                node=node,
                agent=agent,
            )
        return node

    def _check_request(self, op: Op, node: object, agent: object) -> str:
        if not is_agent_id(agent):
            raise InvalidRequestError(
                f"agent must be a non-empty string of at most {MAX_AGENT_ID} printable "
                f"characters (the agent's id), got {agent!r}",
                op=op.value,
                node=node,
                agent=agent,
            )
        known = self._known(op.value, node, agent)
        if self._status[known] is Status.DONE:
            raise self._refuse(
                InvalidTransitionError, op, known, agent, "it is already done; done is final"
            )
        return known

    def _check_owner(self, op: Op, node: str, agent: str) -> None:
        owner = self._owner[node]
        if owner is None:
            raise self._refuse(
                NotOwnerError,
                op,
                node,
                agent,
                f"it is not claimed; claim it before you {op.value} it",
            )
        if owner != agent:
            raise self._refuse(
                NotOwnerError,
                op,
                node,
                agent,
                f"it is owned by {owner!r}; only its owner may {op.value} it",
            )

    def _check_preconditions(self, op: Op, node: str, agent: str) -> None:
        missing = self._missing(node)
        if missing:
            raise self._refuse(
                PreconditionError,
                op,
                node,
                agent,
                f"preconditions {missing} are not done; they must be done before it can "
                f"{'start' if op is Op.START else 'be done'}",
            )

    @staticmethod
    def _refuse(
        kind: type[TaskTreeError], op: Op, node: str, agent: str, reason: str
    ) -> TaskTreeError:
        return kind(reason, op=op.value, node=node, agent=agent)

    def _commit(self, op: Op, node: str, agent: str, updates: _Update) -> Change:
        changed = tuple(
            NodeState(n, *updates[n])
            for n in self._definition.ids
            if n in updates and updates[n] != (self._status[n], self._owner[n])
        )
        for state in changed:
            self._status[state.node] = state.status
            self._owner[state.node] = state.owner
        self._version += 1
        return Change(op=op, node=node, agent=agent, version=self._version, changes=changed)
