"""Random requests by random agents on the construction tree keep every invariant.

The invariants are checked on the snapshot with code independent of the tree's own checks,
and the log of accepted requests must replay to the same state.
"""

from __future__ import annotations

import json
from typing import Any

from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from cobench.tasks import (
    Change,
    Op,
    TaskTree,
    TaskTreeError,
    load_task_definition,
    state_problems,
)
from cobench.tasks.snapshot import read_snapshot

DEFINITION = load_task_definition("construction")
IDS = list(DEFINITION.ids)
OPS = [op.value for op in Op]
AGENTS = ["a", "b", "c"]
BAD_AGENTS: list[object] = ["", "  ", None, 7]
UNFINISHED = ("available", "claimed", "active", "failed")

Request = tuple[object, object, object]


def flatten(snapshot: dict[str, Any]) -> tuple[dict[str, dict[str, Any]], dict[str, str | None]]:
    """Nodes of a snapshot by id, and each node's parent id."""
    nodes: dict[str, dict[str, Any]] = {}
    parents: dict[str, str | None] = {}
    stack: list[tuple[dict[str, Any], str | None]] = [(snapshot["root"], None)]
    while stack:
        current, parent = stack.pop()
        nodes[current["id"]] = current
        parents[current["id"]] = parent
        stack.extend((child, current["id"]) for child in current["children"])
    return nodes, parents


def descendants(node: dict[str, Any]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for child in node["children"]:
        out.append(child)
        out.extend(descendants(child))
    return out


class TaskTreeMachine(RuleBasedStateMachine):
    """One construction tree, three agents and some invalid ones, arbitrary requests."""

    def __init__(self) -> None:
        super().__init__()
        self.tree = TaskTree(DEFINITION)
        self.log: list[tuple[str, str, str]] = []
        self.ever_done: set[str] = set()

    def attempt(self, op: object, node: object, agent: object) -> bool:
        """Send one request; check the accept/refuse contract; True if accepted."""
        before, version = self.tree.snapshot(), self.tree.version
        refusal: TaskTreeError | None = None
        try:
            change = self.tree.apply(op, node, agent)  # type: ignore[arg-type]
        except TaskTreeError as err:
            refusal = err
        if refusal is not None:
            assert str(refusal)
            assert self.tree.snapshot() == before, "a refusal changed the tree"
            assert self.tree.version == version
            return False
        assert isinstance(change, Change)
        assert self.tree.version == version + 1 == change.version
        assert (change.op.value, change.node, change.agent) == (op, node, agent)
        assert change.changes, "an accepted request must change something"
        assert agent in AGENTS
        self.check_change_matches(before, change)
        self.log.append((str(op), str(node), str(agent)))
        return True

    def check_change_matches(self, before: dict[str, Any], change: Change) -> None:
        old, _ = flatten(before)
        new, _ = flatten(self.tree.snapshot())
        reported = {s.node: (s.status.value, s.owner) for s in change.changes}
        for node_id in IDS:
            now = (new[node_id]["status"], new[node_id]["owner"])
            then = (old[node_id]["status"], old[node_id]["owner"])
            if node_id in reported:
                assert reported[node_id] == now != then
            else:
                assert now == then

    @rule(
        op=st.sampled_from([*OPS, "explode", None]),
        node=st.sampled_from([*IDS, "ghost", "", None]),
        agent=st.sampled_from([*AGENTS, *BAD_AGENTS]),
    )
    def request(self, op: object, node: object, agent: object) -> None:
        self.attempt(op, node, agent)

    @rule(
        agent=st.sampled_from(AGENTS),
        ops=st.permutations(OPS),
        nodes=st.permutations(IDS),
    )
    def some_valid_request(self, agent: str, ops: list[str], nodes: list[str]) -> None:
        """Find one request this agent may make (random order) and make it."""
        for op in ops:
            for node in nodes:
                if self.attempt(op, node, agent):
                    return

    @rule(agent=st.sampled_from(AGENTS), nodes=st.permutations(IDS))
    def make_progress(self, agent: str, nodes: list[str]) -> None:
        """Prefer finishing, then starting, then claiming: drives the task towards done."""
        for op in ("complete", "start", "claim"):
            for node in nodes:
                if self.attempt(op, node, agent):
                    return

    @precondition(lambda self: self.tree.version > 0)
    @rule(data=st.data())
    def restore_round_trip(self, data: st.DataObject) -> None:
        snapshot = json.loads(json.dumps(self.tree.snapshot()))
        copy = TaskTree.from_snapshot(DEFINITION, snapshot)
        assert copy.snapshot() == self.tree.snapshot()
        if data.draw(st.booleans()):
            self.tree = copy  # carry on with the restored tree

    @invariant()
    def invariants_hold(self) -> None:
        snapshot = self.tree.snapshot()
        nodes, parents = flatten(snapshot)
        assert set(nodes) == set(IDS)
        assert snapshot["version"] == self.tree.version == len(self.log)
        for node_id, node in nodes.items():
            status, owner = node["status"], node["owner"]
            # one owner per node, and only real agents own anything
            assert owner is None or owner in AGENTS
            assert status in (*UNFINISHED, "done")
            if status == "available":
                assert owner is None
            if status in ("claimed", "active", "failed"):
                assert owner is not None
            # an owned unfinished node's unfinished descendants have the same owner
            if owner is not None and status != "done":
                for sub in descendants(node):
                    if sub["status"] != "done":
                        assert sub["owner"] == owner, (node_id, sub["id"])
            # nothing active or done before its preconditions (and its ancestors') are done
            if status in ("active", "done"):
                holder: str | None = node_id
                while holder is not None:
                    for pre in nodes[holder]["preconditions"]:
                        assert nodes[pre]["status"] == "done", (node_id, pre)
                    holder = parents[holder]
            # a composite is done iff all its children are done
            if node["children"]:
                all_done = all(c["status"] == "done" for c in node["children"])
                assert all_done == (status == "done"), node_id
                assert status != "failed"
        # done is final
        done = {n for n, node in nodes.items() if node["status"] == "done"}
        assert self.ever_done <= done
        self.ever_done = done
        # roles offered are exactly those nobody holds any unfinished part of
        free = tuple(
            role["id"]
            for role in snapshot["root"]["children"]
            if role["status"] != "done"
            and all(n["owner"] is None for n in [role, *descendants(role)] if n["status"] != "done")
        )
        assert self.tree.available_roles() == free
        assert state_problems(DEFINITION, read_snapshot(DEFINITION, snapshot)) == []

    @invariant()
    def replay_reproduces_state(self) -> None:
        replayed = TaskTree(DEFINITION)
        for op, node, agent in self.log:
            replayed.apply(op, node, agent)
        assert replayed.snapshot() == self.tree.snapshot()


TaskTreeMachine.TestCase.settings = settings(
    max_examples=150, stateful_step_count=40, deadline=None
)
test_task_tree_state_machine = TaskTreeMachine.TestCase
