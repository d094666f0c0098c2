"""Restoring a task tree from a snapshot: round trips, and refusal of bad snapshots."""

from __future__ import annotations

import copy
import json
from typing import Any

import pytest

from cobench.tasks import (
    SnapshotError,
    Status,
    TaskTree,
    load_task_definition,
    parse_definition,
    state_problems,
)
from cobench.tasks.snapshot import read_snapshot

DEFINITION = load_task_definition("construction")


def played() -> TaskTree:
    tree = TaskTree(DEFINITION)
    for op, node, agent in [
        ("claim", "join_bases", "a"),
        ("start", "locate_blue", "a"),
        ("complete", "locate_blue", "a"),
        ("claim", "pickup_red", "b"),
        ("start", "pickup_red", "b"),
        ("fail", "pickup_red", "b"),
    ]:
        tree.apply(op, node, agent)
    return tree


def find(snapshot: dict[str, Any], node_id: str) -> dict[str, Any]:
    stack = [snapshot["root"]]
    while stack:
        current = stack.pop()
        if current["id"] == node_id:
            return current
        stack.extend(current["children"])
    raise KeyError(node_id)


def test_round_trip_through_json() -> None:
    tree = played()
    data = json.loads(json.dumps(tree.snapshot()))
    again = TaskTree.from_snapshot(DEFINITION, data)
    assert again.snapshot() == tree.snapshot()
    assert again.version == tree.version == 6
    assert again.status("pickup_red") is Status.FAILED
    again.start("pickup_red", "b")  # the restored tree keeps working
    assert again.version == 7


def test_restore_replaces_state() -> None:
    tree = TaskTree(DEFINITION)
    tree.claim("build", "z")
    tree.restore(played().snapshot())
    assert tree.snapshot() == played().snapshot()


def test_fresh_and_played_states_have_no_problems() -> None:
    for tree in (TaskTree(DEFINITION), played()):
        assert state_problems(DEFINITION, read_snapshot(DEFINITION, tree.snapshot())) == []


def corrupt(edit: str) -> dict[str, Any]:
    snap = copy.deepcopy(played().snapshot())
    if edit == "task":
        snap["task"] = "other"
    elif edit == "version":
        snap["version"] = -1
    elif edit == "version-bool":
        snap["version"] = True
    elif edit == "extra-key":
        snap["when"] = 3.0
    elif edit == "status":
        find(snap, "push_blue")["status"] = "paused"
    elif edit == "owner-type":
        find(snap, "push_blue")["owner"] = 5
    elif edit == "structure":
        find(snap, "join_bases")["children"].pop()
    elif edit == "renamed":
        find(snap, "push_blue")["id"] = "shove_blue"
    elif edit == "kind":
        find(snap, "join_bases")["kind"] = "parallel"
    elif edit == "node-key":
        find(snap, "push_blue")["colour"] = "blue"
    elif edit == "available-owned":
        find(snap, "rest_place")["owner"] = "c"
    elif edit == "claimed-unowned":
        find(snap, "push_blue")["owner"] = None
    elif edit == "split-claim":
        find(snap, "push_blue")["owner"] = "b"
    elif edit == "composite-done":
        find(snap, "join_bases")["status"] = "done"
    elif edit == "children-done":
        for node_id in ("push_blue", "rest_join"):
            find(snap, node_id)["status"] = "done"
    elif edit == "early-active":
        find(snap, "rest_join")["status"] = "active"
    elif edit == "failed-composite":
        find(snap, "join_bases")["status"] = "failed"
    elif edit == "not-mapping":
        find(snap, "join_bases")["children"][0] = "locate_blue"
    return snap


@pytest.mark.parametrize(
    ("edit", "fragment"),
    [
        ("task", "expected task 'construction'"),
        ("version", "'version' must be an int >= 0"),
        ("version-bool", "'version' must be an int >= 0"),
        ("extra-key", "exactly the keys"),
        ("status", "node 'push_blue': status 'paused' is not one of"),
        ("owner-type", "node 'push_blue': owner must be null or a non-empty string"),
        ("structure", "node 'join_bases': expected 'children' to be a list of 3"),
        ("renamed", "node 'push_blue': 'id' is 'shove_blue'"),
        ("kind", "node 'join_bases': 'kind' is 'parallel'"),
        ("node-key", "node 'push_blue': unknown key(s) ['colour']"),
        ("available-owned", "'rest_place' is available but owned by 'c'"),
        ("claimed-unowned", "'push_blue' is claimed but has no owner"),
        ("split-claim", "'push_blue' is owned by 'b' inside 'a''s claim"),
        ("composite-done", "'join_bases' is done but not all of its children are done"),
        ("children-done", "'join_bases' is active but all of its children are done"),
        ("early-active", "'rest_join' is active before its preconditions ['push_blue']"),
        ("failed-composite", "only skills fail"),
        ("not-mapping", "node 'locate_blue': expected a mapping"),
    ],
)
def test_bad_snapshots_are_refused_and_change_nothing(edit: str, fragment: str) -> None:
    tree = played()
    before = tree.snapshot()
    with pytest.raises(SnapshotError) as info:
        tree.restore(corrupt(edit))
    assert fragment in str(info.value), str(info.value)
    assert tree.snapshot() == before


def test_snapshot_must_be_a_mapping() -> None:
    with pytest.raises(SnapshotError, match="must be a mapping"):
        TaskTree.from_snapshot(DEFINITION, [])


def test_snapshot_of_another_definition_is_refused() -> None:
    other = parse_definition(
        {
            "name": "construction",
            "root": {"id": "build", "kind": "parallel", "children": [
                {"id": "x", "kind": "skill", "skill": "x"},
            ]},
        }
    )  # fmt: skip
    with pytest.raises(SnapshotError, match="node 'build'"):
        TaskTree.from_snapshot(other, played().snapshot())
