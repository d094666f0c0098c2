"""Rules of the task tree: every op, every refusal, and that a refusal changes nothing."""

from __future__ import annotations

import json
import re

import pytest

from cobench.tasks import (
    AlreadyClaimedError,
    Change,
    InvalidRequestError,
    InvalidTransitionError,
    NodeState,
    NotOwnerError,
    Op,
    PreconditionError,
    Status,
    TaskTree,
    TaskTreeError,
    UnknownNodeError,
    load_task,
    load_task_definition,
)

Request = tuple[str, str, str]

DEFINITION = load_task_definition("construction")


def fresh() -> TaskTree:
    return TaskTree(DEFINITION)


def run(tree: TaskTree, *requests: Request) -> TaskTree:
    for op, node, agent in requests:
        tree.apply(op, node, agent)
    return tree


def statuses(tree: TaskTree) -> dict[str, str]:
    return {n: tree.status(n).value for n in tree.definition.ids}


JOIN = ("claim", "join_bases", "a")
TOP = ("claim", "place_top", "b")
LOCATE = [JOIN, ("start", "locate_blue", "a"), ("complete", "locate_blue", "a")]
BASES_JOINED = [*LOCATE, ("start", "push_blue", "a"), ("complete", "push_blue", "a")]


# -- fresh tree and queries ------------------------------------------------------------------


def test_fresh_tree() -> None:
    tree = fresh()
    assert tree.version == 0
    assert set(statuses(tree).values()) == {"available"}
    assert all(tree.owner(n) is None for n in tree.definition.ids)
    assert tree.available_roles() == ("join_bases", "place_top")


def test_status_enum() -> None:
    assert [s.value for s in Status] == ["available", "claimed", "active", "done", "failed"]
    assert all(isinstance(s, str) and s.__doc__ for s in Status)
    assert Status("done") is Status.DONE


def test_queries_on_unknown_nodes_raise() -> None:
    tree = fresh()
    with pytest.raises(UnknownNodeError, match="no such node"):
        tree.status("ghost")
    with pytest.raises(UnknownNodeError):
        tree.owner("ghost")
    with pytest.raises(UnknownNodeError):
        tree.ready("ghost")


def test_ready_follows_preconditions() -> None:
    tree = fresh()
    assert tree.ready("locate_blue")
    assert not tree.ready("push_blue")
    run(tree, *LOCATE)
    assert tree.ready("push_blue")
    assert not tree.ready("place_red")


# -- claim -----------------------------------------------------------------------------------


def test_claim_takes_the_whole_unfinished_subtree() -> None:
    tree = fresh()
    change = tree.claim("join_bases", "a")
    assert change == Change(
        op=Op.CLAIM,
        node="join_bases",
        agent="a",
        version=1,
        changes=tuple(
            NodeState(n, Status.CLAIMED, "a")
            for n in ("join_bases", "locate_blue", "push_blue", "rest_join")
        ),
    )
    assert tree.version == 1
    assert tree.owner("push_blue") == "a"
    assert tree.status("build") is Status.AVAILABLE
    assert tree.available_roles() == ("place_top",)


def test_claim_does_not_wait_for_preconditions() -> None:
    tree = fresh()
    tree.claim("place_red", "b")
    assert tree.status("place_red") is Status.CLAIMED
    assert tree.available_roles() == ("join_bases",)  # place_top holds an owned node


def test_claim_skips_done_nodes_and_keeps_their_history() -> None:
    tree = run(fresh(), *LOCATE, ("release", "join_bases", "a"))
    change = tree.claim("join_bases", "b")
    assert [s.node for s in change.changes] == ["join_bases", "push_blue", "rest_join"]
    assert tree.status("locate_blue") is Status.DONE
    assert tree.owner("locate_blue") == "a"


def test_whole_root_can_be_claimed_by_one_agent() -> None:
    tree = fresh()
    tree.claim("build", "solo")
    assert {tree.owner(n) for n in tree.definition.ids} == {"solo"}
    assert tree.available_roles() == ()


# -- start -----------------------------------------------------------------------------------


def test_start_activates_the_node_and_its_claimed_ancestors() -> None:
    tree = run(fresh(), JOIN)
    change = tree.start("locate_blue", "a")
    assert change.changes == (
        NodeState("join_bases", Status.ACTIVE, "a"),
        NodeState("locate_blue", Status.ACTIVE, "a"),
    )
    assert tree.status("build") is Status.AVAILABLE  # unowned ancestors are left alone


def test_start_a_composite() -> None:
    tree = run(fresh(), JOIN)
    tree.start("join_bases", "a")
    assert tree.status("join_bases") is Status.ACTIVE
    assert tree.status("locate_blue") is Status.CLAIMED


def test_start_waits_for_explicit_precondition() -> None:
    tree = run(fresh(), TOP, ("start", "pickup_red", "b"), ("complete", "pickup_red", "b"))
    with pytest.raises(PreconditionError, match=re.escape("preconditions ['push_blue']")):
        tree.start("place_red", "b")
    run(tree, *BASES_JOINED)
    tree.start("place_red", "b")
    assert tree.status("place_red") is Status.ACTIVE


def test_start_waits_for_previous_sibling_of_a_sequence() -> None:
    tree = run(fresh(), JOIN)
    with pytest.raises(PreconditionError, match=re.escape("['locate_blue'] are not done")):
        tree.start("push_blue", "a")


def test_failed_skill_can_be_started_again() -> None:
    tree = run(fresh(), JOIN, ("start", "locate_blue", "a"), ("fail", "locate_blue", "a"))
    tree.start("locate_blue", "a")
    assert tree.status("locate_blue") is Status.ACTIVE
    tree.complete("locate_blue", "a")
    assert tree.status("locate_blue") is Status.DONE


# -- complete --------------------------------------------------------------------------------


def test_complete_from_claimed_or_active() -> None:
    tree = run(fresh(), JOIN)
    tree.complete("locate_blue", "a")  # claimed -> done
    tree.start("push_blue", "a")
    tree.complete("push_blue", "a")  # active -> done
    assert tree.status("push_blue") is Status.DONE
    assert tree.owner("push_blue") == "a"


def test_last_child_completes_composites_in_the_same_change() -> None:
    tree = run(fresh(), *BASES_JOINED, ("start", "rest_join", "a"))
    version = tree.version
    change = tree.complete("rest_join", "a")
    assert tree.version == version + 1 == change.version
    assert change.changes == (
        NodeState("join_bases", Status.DONE, "a"),
        NodeState("rest_join", Status.DONE, "a"),
    )
    assert tree.status("build") is Status.AVAILABLE
    assert tree.available_roles() == ("place_top",)


def test_both_roles_finish_the_root() -> None:
    tree = run(
        fresh(),
        JOIN,
        TOP,
        ("start", "locate_blue", "a"),
        ("start", "pickup_red", "b"),  # first actions of both roles run in parallel
        ("complete", "locate_blue", "a"),
        ("complete", "pickup_red", "b"),
        ("start", "push_blue", "a"),
        ("complete", "push_blue", "a"),
        ("start", "place_red", "b"),
        ("complete", "place_red", "b"),
        ("start", "rest_join", "a"),
        ("complete", "rest_join", "a"),
        ("start", "rest_place", "b"),
    )
    change = tree.complete("rest_place", "b")
    assert [s.node for s in change.changes] == ["build", "place_top", "rest_place"]
    assert set(statuses(tree).values()) == {"done"}
    assert tree.owner("build") is None  # nobody claimed the root
    assert tree.version == 14
    assert tree.available_roles() == ()


def test_apply_accepts_op_enum_and_strings() -> None:
    tree = fresh()
    assert tree.apply(Op.CLAIM, "join_bases", "a").op is Op.CLAIM
    assert tree.apply("release", "join_bases", "a").op is Op.RELEASE


# -- fail and release ------------------------------------------------------------------------


def test_fail_marks_only_the_skill() -> None:
    tree = run(fresh(), JOIN, ("start", "locate_blue", "a"))
    change = tree.fail("locate_blue", "a")
    assert change.changes == (NodeState("locate_blue", Status.FAILED, "a"),)
    assert tree.status("join_bases") is Status.ACTIVE


def test_release_returns_unfinished_work_and_keeps_done_work() -> None:
    tree = run(fresh(), *LOCATE, ("start", "push_blue", "a"), ("fail", "push_blue", "a"))
    change = tree.release("join_bases", "a")
    assert change.changes == tuple(
        NodeState(n, Status.AVAILABLE, None) for n in ("join_bases", "push_blue", "rest_join")
    )
    assert tree.status("locate_blue") is Status.DONE
    assert tree.available_roles() == ("join_bases", "place_top")


def test_release_a_separately_claimed_leaf() -> None:
    tree = run(fresh(), ("claim", "pickup_red", "b"))
    tree.release("pickup_red", "b")
    assert tree.owner("pickup_red") is None
    assert tree.status("pickup_red") is Status.AVAILABLE


# -- change records --------------------------------------------------------------------------


def test_change_is_frozen_and_json_able() -> None:
    change = fresh().claim("place_top", "b")
    with pytest.raises(AttributeError):
        change.version = 7  # type: ignore[misc]
    data = json.loads(json.dumps(change.to_dict()))
    assert data["op"] == "claim"
    assert data["version"] == 1
    assert data["changes"][0] == {"node": "place_top", "status": "claimed", "owner": "b"}


def test_snapshot_shape() -> None:
    tree = run(fresh(), JOIN)
    snap = json.loads(json.dumps(tree.snapshot()))
    assert snap["version"] == 1
    assert snap["task"] == "construction"
    root = snap["root"]
    assert root["id"] == "build"
    assert "skill" not in root
    assert {"id", "name", "kind", "status", "owner", "preconditions", "children"} <= set(root)
    join = root["children"][0]
    assert (join["status"], join["owner"]) == ("claimed", "a")
    push = join["children"][1]
    assert push["skill"] == "push_blue"
    assert push["preconditions"] == ["locate_blue"]
    assert push["children"] == []
    place_red = root["children"][1]["children"][1]
    assert place_red["preconditions"] == ["pickup_red", "push_blue"]
    assert place_red["name"] == "Place Red Block"


# -- refusals --------------------------------------------------------------------------------

FAILED_LOCATE = [JOIN, ("start", "locate_blue", "a"), ("fail", "locate_blue", "a")]

Refusal = tuple[str, list[Request], tuple[object, object, object], type[TaskTreeError], str]
"""(test id, setup requests, refused request, expected error, fragment of its message)"""

REFUSALS: list[Refusal] = [
    # request itself
    ("empty agent", [], ("claim", "join_bases", ""), InvalidRequestError, "non-empty string"),
    ("blank agent", [], ("claim", "join_bases", "  "), InvalidRequestError, "non-empty string"),
    ("agent not str", [], ("claim", "join_bases", 3), InvalidRequestError, "got 3"),
    ("agent None", [JOIN], ("release", "join_bases", None), InvalidRequestError, "got None"),
    ("unknown op", [], ("steal", "join_bases", "a"), InvalidRequestError, "unknown op 'steal'"),
    ("op not str", [], (None, "join_bases", "a"), InvalidRequestError, "unknown op None"),
    ("node not str", [], ("claim", 5, "a"), InvalidRequestError, "node must be a node id"),
    ("unknown node", [], ("claim", "ghost", "a"), UnknownNodeError, "has no such node"),
    ("unknown node start", [JOIN], ("start", "ghost", "a"), UnknownNodeError, "no such node"),
    # claim
    ("claimed by other", [JOIN], ("claim", "join_bases", "b"), AlreadyClaimedError,
     "'join_bases' is already claimed by 'a'"),
    ("descendant claimed by other", [JOIN], ("claim", "push_blue", "b"), AlreadyClaimedError,
     "'push_blue' is already claimed by 'a'"),
    ("ancestor of other's claim", [("claim", "place_red", "b")], ("claim", "build", "a"),
     AlreadyClaimedError, "'place_red' is already claimed by 'b'"),
    ("ancestor of own claim", [("claim", "place_red", "b")], ("claim", "place_top", "b"),
     AlreadyClaimedError, "release it first"),
    ("claim again", [JOIN], ("claim", "join_bases", "a"), InvalidTransitionError,
     "you already own it"),
    ("claim own descendant", [JOIN], ("claim", "rest_join", "a"), InvalidTransitionError,
     "you already own it"),
    ("claim done", LOCATE, ("claim", "locate_blue", "b"), InvalidTransitionError,
     "already done"),
    ("claim failed", FAILED_LOCATE, ("claim", "locate_blue", "b"), AlreadyClaimedError,
     "claimed by 'a'"),
    # release
    ("release unowned", [], ("release", "join_bases", "a"), NotOwnerError, "it is not claimed"),
    ("release other's", [JOIN], ("release", "join_bases", "b"), NotOwnerError,
     "owned by 'a'; only its owner may release it"),
    ("release part of a claim", [JOIN], ("release", "push_blue", "a"), InvalidTransitionError,
     "through your claim on 'join_bases'"),
    ("release done", LOCATE, ("release", "locate_blue", "a"), InvalidTransitionError,
     "already done"),
    # start
    ("start unowned", [], ("start", "locate_blue", "a"), NotOwnerError, "not claimed"),
    ("start other's", [JOIN], ("start", "locate_blue", "b"), NotOwnerError, "owned by 'a'"),
    ("start active", [JOIN, ("start", "locate_blue", "a")], ("start", "locate_blue", "a"),
     InvalidTransitionError, "it is active"),
    ("start done", LOCATE, ("start", "locate_blue", "a"), InvalidTransitionError, "already done"),
    ("start before sibling", [JOIN], ("start", "rest_join", "a"), PreconditionError,
     "['push_blue'] are not done"),
    ("start before explicit", [TOP, ("complete", "pickup_red", "b")],
     ("start", "place_red", "b"), PreconditionError, "['push_blue']"),
    # complete
    ("complete unowned", [], ("complete", "locate_blue", "a"), NotOwnerError, "not claimed"),
    ("complete other's", [JOIN], ("complete", "locate_blue", "b"), NotOwnerError,
     "owned by 'a'"),
    ("complete failed", FAILED_LOCATE, ("complete", "locate_blue", "a"),
     InvalidTransitionError, "it is failed"),
    ("complete done", LOCATE, ("complete", "locate_blue", "a"), InvalidTransitionError,
     "already done"),
    ("complete composite early", LOCATE, ("complete", "join_bases", "a"),
     InvalidTransitionError, "children ['push_blue', 'rest_join'] are not done"),
    ("complete before sibling", [JOIN], ("complete", "push_blue", "a"), PreconditionError,
     "['locate_blue'] are not done"),
    ("complete before explicit", [TOP, ("complete", "pickup_red", "b")],
     ("complete", "place_red", "b"), PreconditionError, "['push_blue']"),
    # fail
    ("fail unowned", [], ("fail", "locate_blue", "a"), NotOwnerError, "not claimed"),
    ("fail other's", [JOIN], ("fail", "locate_blue", "c"), NotOwnerError, "owned by 'a'"),
    ("fail composite", [JOIN], ("fail", "join_bases", "a"), InvalidTransitionError,
     "only skill nodes can fail"),
    ("fail failed", FAILED_LOCATE, ("fail", "locate_blue", "a"), InvalidTransitionError,
     "already failed"),
    ("fail done", LOCATE, ("fail", "locate_blue", "a"), InvalidTransitionError, "already done"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("setup", "request_", "error", "fragment"),
    [case[1:] for case in REFUSALS],
    ids=[case[0] for case in REFUSALS],
)
def test_refusal_changes_nothing(
    setup: list[Request],
    request_: tuple[object, object, object],
    error: type[TaskTreeError],
    fragment: str,
) -> None:
    tree = run(fresh(), *setup)
    before, version = tree.snapshot(), tree.version
    op, node, agent = request_
    with pytest.raises(error) as info:
        tree.apply(op, node, agent)  # type: ignore[arg-type]
    message = str(info.value)
    assert fragment in message, message
    assert isinstance(info.value, ValueError)
    assert (info.value.op, info.value.node, info.value.agent) == (str(op), node, agent)
    assert repr(node) in message
    assert tree.snapshot() == before
    assert tree.version == version


@pytest.mark.parametrize("op", [o.value for o in Op])
def test_direct_methods_refuse_like_apply(op: str) -> None:
    tree = fresh()
    with pytest.raises(InvalidRequestError):
        getattr(tree, op)("join_bases", "")
    with pytest.raises(UnknownNodeError):
        getattr(tree, op)("ghost", "a")
    assert tree.version == 0


def test_error_codes_are_distinct() -> None:
    kinds = [
        InvalidRequestError,
        UnknownNodeError,
        NotOwnerError,
        AlreadyClaimedError,
        PreconditionError,
        InvalidTransitionError,
    ]
    assert len({k.code for k in kinds}) == len(kinds)
    assert all(issubclass(k, TaskTreeError) and issubclass(k, ValueError) for k in kinds)


def test_tree_requires_a_definition() -> None:
    with pytest.raises(TypeError, match="expected a TaskDefinition"):
        TaskTree({"name": "x"})  # type: ignore[arg-type]


def test_load_task_gives_independent_trees() -> None:
    one, two = load_task("construction"), load_task("construction")
    one.claim("build", "a")
    assert two.version == 0


@pytest.mark.parametrize("agent", ["robot\nbuild [parallel] done", "\x1b[2Jrobot", "a" * 129, "  "])
def test_agent_ids_that_could_forge_views_or_logs_are_refused(agent: str) -> None:
    tree = load_task("construction")
    with pytest.raises(InvalidRequestError, match="agent"):
        tree.claim("join_bases", agent)
    assert tree.version == 0
    assert tree.owner("join_bases") is None
