"""Observation and snapshot checks: malformed input is refused with a clear ValueError."""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from planhelpers import AGENT, grid_keyframes, grid_tree, observe, zero_force

from cobench.planning import Observation, ObservationError, RolePlanner, read_task_view
from cobench.tasks import Status, load_task


def construction() -> dict[str, Any]:
    return load_task("construction").snapshot()


def node(snapshot: dict[str, Any], node_id: str) -> dict[str, Any]:
    stack = [snapshot["root"]]
    while stack:
        current = stack.pop()
        if current["id"] == node_id:
            return current
        stack.extend(current["children"])
    raise KeyError(node_id)


def test_reads_the_construction_snapshot() -> None:
    view = read_task_view(construction())
    assert view.task == "construction"
    assert [r.id for r in view.roles] == ["join_bases", "place_top"]
    assert list(view.leaves) == [
        "locate_blue", "push_blue", "rest_join", "pickup_red", "place_red", "rest_place"
    ]  # fmt: skip
    assert view.leaves["rest_place"].skill == "rest"
    assert view.leaves["place_red"].role == "place_top"
    assert set(view.leaves["place_red"].required) == {"pickup_red", "push_blue"}
    assert view.skill_names == {"locate_blue", "push_blue", "pickup_red", "place_red", "rest"}
    assert all(s is Status.AVAILABLE for s in view.status.values())


def _set(path: str, value: object) -> Callable[[dict[str, Any]], None]:
    node_id, key = path.split(".")

    def edit(snapshot: dict[str, Any]) -> None:
        target = snapshot["root"] if node_id == "root" else node(snapshot, node_id)
        target[key] = value

    return edit


def _drop_top(key: str) -> Callable[[dict[str, Any]], None]:
    return lambda snapshot: snapshot.pop(key)


def _duplicate(snapshot: dict[str, Any]) -> None:
    node(snapshot, "rest_place")["id"] = "rest_join"


def _skill_root(snapshot: dict[str, Any]) -> None:
    snapshot["root"] = node(snapshot, "locate_blue")


def _top(key: str, value: object) -> Callable[[dict[str, Any]], None]:
    return lambda snapshot: snapshot.__setitem__(key, value)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_drop_top("root"), r"missing key\(s\) \['root'\]"),
        (_top("version", -1), r"'version' must be an int >= 0, got -1"),
        (_top("version", True), r"'version' must be an int >= 0"),
        (_top("task", 3), r"'task' must be a string"),
        (_top("root", []), r"root: expected a node mapping, got list"),
        (_set("push_blue.kind", "leaf"), r"node 'push_blue': 'kind' is 'leaf', expected one of"),
        (_set("push_blue.status", "busy"), r"node 'push_blue': 'status' is 'busy'"),
        (_set("push_blue.owner", ""), r"node 'push_blue': 'owner' must be null or a non-empty"),
        (_set("push_blue.skill", None), r"node 'push_blue': a skill node needs 'skill'"),
        (_set("push_blue.preconditions", "locate_blue"), r"'preconditions' must be a list"),
        (_set("place_red.preconditions", ["push_it"]), r"preconditions \['push_it'\] name no node"),
        (_set("join_bases.children", []), r"node 'join_bases': a sequence node needs at least one"),
        (_set("join_bases.children", {}), r"node 'join_bases': 'children' must be a list"),
        (_set("push_blue.children", [{"id": "x"}]), r"a skill node is a leaf, but it has 1"),
        (_set("push_blue.id", 7), r"child 1 of 'join_bases': 'id' must be a non-empty string"),
        (_duplicate, r"node id 'rest_join' appears more than once"),
        (_skill_root, r"the root 'locate_blue' is a skill"),
    ],
)
def test_malformed_snapshots_are_refused(
    edit: Callable[[dict[str, Any]], None], message: str
) -> None:
    snapshot = construction()
    edit(snapshot)
    with pytest.raises(ObservationError, match=message) as caught:
        observe(snapshot)
    assert isinstance(caught.value, ValueError)
    assert str(caught.value).startswith("snapshot: ")


def test_a_snapshot_that_is_not_a_mapping_is_refused() -> None:
    with pytest.raises(ValueError, match="snapshot: expected a mapping, got list"):
        observe([])  # type: ignore[arg-type]


def test_unknown_skills_in_keyframes_are_refused() -> None:
    with pytest.raises(ValueError, match=r"keyframes name unknown skill\(s\) \['pour_milk'\]"):
        observe(construction(), keyframes={"pour_milk": [[0.0, 0.0]], "rest": [[0.1, 0.1]]})


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ([0.1, 0.2], r"expected a \(K, d\) array of positions, got shape \(2,\)"),
        ([[[0.1, 0.2]]], r"got shape \(1, 1, 2\)"),
        ([[0.1, float("nan")]], "positions must be finite"),
        ([[0.1], [0.2, 0.3]], r"expected a \(K, d\) array"),
        ("here", r"expected a \(K, d\) array"),
    ],
)
def test_bad_keyframe_positions_are_refused(raw: object, message: str) -> None:
    with pytest.raises(ValueError, match=rf"keyframes\['rest'\]: .*{message}"):
        observe(construction(), keyframes={"rest": raw})


def test_keyframes_must_share_one_dimension() -> None:
    with pytest.raises(ValueError, match=r"keyframes mix dimensions \[2, 3\]"):
        observe(construction(), keyframes={"rest": [[0.0, 0.0]], "push_blue": [[0.0, 0.0, 0.1]]})


def test_keyframes_are_copied_read_only() -> None:
    raw = np.array([[0.1, 0.2]])
    obs = observe(construction(), keyframes={"rest": raw})
    raw[0, 0] = 9.0
    assert obs.positions["rest"][0, 0] == 0.1
    assert not obs.positions["rest"].flags.writeable
    empty = observe(construction(), keyframes={"rest": []})
    assert empty.positions["rest"].shape[0] == 0


def test_the_snapshot_is_read_once() -> None:
    snapshot = construction()
    obs = observe(snapshot)
    node(snapshot, "locate_blue")["status"] = "done"
    assert obs.tree.leaves["locate_blue"].status is Status.AVAILABLE


@pytest.mark.parametrize(
    ("order", "message"),
    [
        (["locate_blue", "join_bases"], r"unknown skill node\(s\) \['join_bases'\]"),
        (["rest"], r"unknown skill node\(s\) \['rest'\]"),
        (["locate_blue", "push_blue", "locate_blue"], r"lists \['locate_blue'\] more than once"),
        ("locate_blue", "must be a sequence of skill node ids"),
        (3, "must be a sequence of skill node ids"),
    ],
)
def test_bad_preferred_orders_are_refused(order: object, message: str) -> None:
    with pytest.raises(ValueError, match=rf"preferred_order {message}|{message}"):
        observe(construction(), preferred_order=order)


def test_role_checks() -> None:
    tree = load_task("construction")
    with pytest.raises(ValueError, match=r"role 'locate_blue' is not a role of the task"):
        observe(tree, role="locate_blue")
    tree.claim("join_bases", "human")
    with pytest.raises(ValueError, match=r"role 'join_bases' is held by \['human'\], not by agent"):
        observe(tree, role="join_bases")
    tree = grid_tree(2, skills=1)
    tree.claim("r0", AGENT)
    tree.start("r0s0", AGENT)
    tree.complete("r0s0", AGENT)
    with pytest.raises(ValueError, match=r"role 'r0' is done: pass role=None"):
        observe(tree, role="r0")
    observe(grid_tree(2), role="r1")  # held by nobody yet (e.g. a claim in flight): allowed


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"executing": True}, "executing/halted need a held role"),
        ({"halted": True}, "executing/halted need a held role"),
        ({"executing": 1, "role": "r0"}, "executing must be a bool, got 1"),
        ({"seed": -1}, "seed must be an int >= 0, got -1"),
        ({"seed": 1.5}, "seed must be an int >= 0"),
        ({"seed": True}, "seed must be an int >= 0"),
        ({"t": float("nan")}, "t must be a finite number of seconds"),
        ({"t": "now"}, "t must be a finite number of seconds"),
        ({"agent": ""}, "agent must be a non-empty string"),
        ({"agent": None}, "agent must be a non-empty string"),
        ({"force": 0.5}, r"force must be a callable points \(N, d\) -> \(N,\), got float"),
        ({"keyframes": [("k0_0", [[0.0, 0.0]])]}, "keyframes must be a mapping"),
    ],
)
def test_bad_fields_are_refused(kw: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        observe(grid_tree(2), **kw)


@pytest.mark.parametrize(
    ("force", "message"),
    [
        (lambda p: np.zeros(len(p) + 1), r"force returned shape \(3,\) for 2 points"),
        (lambda p: np.zeros((len(p), 1)), r"force returned shape \(2, 1\)"),
        (lambda p: np.full(len(p), np.nan), "force returned non-finite values"),
    ],
)
def test_a_bad_force_function_is_reported(force: Callable[..., Any], message: str) -> None:
    obs = observe(grid_tree(2), force=force, keyframes=grid_keyframes(2))
    with pytest.raises(ValueError, match=message):
        RolePlanner("peer").decide(obs)


def test_decide_does_not_touch_its_inputs() -> None:
    snapshot = construction()
    before = copy.deepcopy(snapshot)
    keyframes = {"rest": np.array([[0.0, 0.0]])}
    obs = Observation(t=0.0, agent=AGENT, snapshot=snapshot, force=zero_force, keyframes=keyframes)
    for mode in ("student", "peer", "instructor"):
        RolePlanner(mode).decide(obs)
    assert snapshot == before
    assert keyframes["rest"].flags.writeable
