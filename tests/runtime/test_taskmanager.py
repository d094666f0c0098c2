"""The task tree manager in process: the same rules as the local tree, bad requests refused
without harm, events and snapshots, persistence, idempotent retries, store failures and races.
"""

from __future__ import annotations

import json
import random
import sqlite3
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cobench.runtime import InProcessBus
from cobench.runtime.codec import encode
from cobench.runtime.tasktree import (
    ADJUST,
    EVENTS,
    GET,
    STATE,
    AdjustRequest,
    StoreError,
    TaskStore,
    TaskTreeClient,
    TaskTreeManager,
)
from cobench.tasks import (
    AlreadyClaimedError,
    InvalidRequestError,
    InvalidTransitionError,
    NotOwnerError,
    PreconditionError,
    Status,
    TaskTree,
    TaskTreeError,
    UnknownNodeError,
    load_task_definition,
    parse_definition,
)

DEFINITION = load_task_definition("construction")
IDS = list(DEFINITION.ids)
OPS = ["claim", "release", "start", "complete", "fail"]
ROLES = ["join_bases", "place_top"]
DEADLINE = 5.0

Step = tuple[str, str, str]

# A whole construction run, with every kind of refusal along the way.
SCRIPT: list[Step] = [
    ("claim", "join_bases", "robot"),
    ("claim", "place_top", "human"),
    ("claim", "locate_blue", "human"),  # already claimed (by robot, through join_bases)
    ("claim", "join_bases", "robot"),  # already own it
    ("claim", "nowhere", "robot"),  # unknown node
    ("claim", "build", "robot"),  # descendants held
    ("start", "push_blue", "robot"),  # precondition locate_blue
    ("start", "locate_blue", "human"),  # not the owner
    ("release", "locate_blue", "robot"),  # held through join_bases
    ("start", "locate_blue", "robot"),
    ("complete", "locate_blue", "robot"),
    ("start", "locate_blue", "robot"),  # done is final
    ("start", "pickup_red", "human"),
    ("complete", "pickup_red", "human"),
    ("start", "place_red", "human"),  # precondition push_blue
    ("fail", "join_bases", "robot"),  # only skills fail
    ("start", "push_blue", "robot"),
    ("fail", "push_blue", "robot"),
    ("fail", "push_blue", "robot"),  # already failed
    ("start", "push_blue", "robot"),  # retry
    ("complete", "push_blue", "robot"),
    ("complete", "join_bases", "robot"),  # children pending
    ("release", "join_bases", "human"),  # not the owner
    ("release", "join_bases", "robot"),  # rest_join back to the pool
    ("claim", "rest_join", "human"),
    ("complete", "rest_join", "human"),  # finishes join_bases
    ("start", "place_red", "human"),
    ("complete", "place_red", "human"),
    ("complete", "rest_place", "human"),  # finishes place_top and build
    ("claim", "build", "robot"),  # done
    ("release", "pickup_red", "nobody"),  # done
    ("claim", "join_bases", "   "),  # blank agent: refused by the tree
    ("bogus", "build", "robot"),  # unknown op: refused by the message schema
    ("claim", "build", ""),  # empty agent: refused by the message schema
]

SCHEMA_REFUSED = {("bogus", "build", "robot"), ("claim", "build", "")}
"""Steps the manager refuses at the message boundary: same error class, its own wording."""


# -- helpers ------------------------------------------------------------------------------


def normal(value: Any) -> Any:
    """``value`` as it looks after a trip through JSON."""
    return json.loads(json.dumps(value))


def wait_until(condition: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + DEADLINE
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.002)


def raw(bus: InProcessBus, payload: bytes) -> dict[str, Any]:
    reply = json.loads(bus.call(ADJUST, payload))
    assert set(reply) == {"ok", "error", "version", "code", "reason"}
    return reply


def request(op: str, node: str, agent: str, request_id: str | None = None) -> bytes:
    return encode(AdjustRequest(op=op, node=node, agent=agent, request_id=request_id))  # type: ignore[arg-type]


Outcome = tuple[Any, ...]


def local_outcome(tree: TaskTree, step: Step, *, wording: bool = True) -> Outcome:
    op, node, agent = step
    try:
        method = getattr(tree, op) if op in OPS else (lambda n, a: tree.apply(op, n, a))
        return ("ok", method(node, agent).version)
    except TaskTreeError as error:
        return (type(error), error.reason, str(error)) if wording else (type(error),)


def remote_outcome(client: TaskTreeClient, step: Step, *, wording: bool = True) -> Outcome:
    op, node, agent = step
    try:
        method = getattr(client, op) if op in OPS else (lambda n, a: client.apply(op, n, a))
        return ("ok", method(node, agent))
    except TaskTreeError as error:
        return (type(error), error.reason, str(error)) if wording else (type(error),)


@contextmanager
def serving(
    bus: InProcessBus, path: Path, *, synchronous: str = "FULL", **options: Any
) -> Iterator[TaskTreeManager]:
    store = TaskStore(path, synchronous=synchronous)
    try:
        with TaskTreeManager(DEFINITION, store, bus, **options) as manager:
            yield manager
    finally:
        store.close()


class Recorder:
    """Everything published on the events and state topics."""

    def __init__(self, bus: InProcessBus) -> None:
        self.events: list[dict[str, Any]] = []
        self.states: list[dict[str, Any]] = []
        bus.subscribe(EVENTS, lambda payload: self.events.append(json.loads(payload)))
        bus.subscribe(STATE, lambda payload: self.states.append(json.loads(payload)))

    def wait_for_version(self, version: int) -> None:
        def caught_up() -> bool:
            return bool(self.states) and self.states[-1]["version"] >= version

        wait_until(caught_up, f"events and state up to version {version}")


@pytest.fixture
def bus() -> Iterator[InProcessBus]:
    bus = InProcessBus()
    try:
        yield bus
    finally:
        bus.close()


@pytest.fixture
def db(tmp_path: Path) -> Path:
    return tmp_path / "construction.taskdb"


@pytest.fixture
def recorder(bus: InProcessBus) -> Recorder:
    return Recorder(bus)


@pytest.fixture
def manager(bus: InProcessBus, db: Path, recorder: Recorder) -> Iterator[TaskTreeManager]:
    with serving(bus, db) as manager:
        yield manager


@pytest.fixture
def client(bus: InProcessBus, manager: TaskTreeManager) -> TaskTreeClient:
    return TaskTreeClient(bus, timeout=DEADLINE)


# -- the same rules as the local tree -----------------------------------------------------


def test_the_script_covers_every_op_and_every_refusal() -> None:
    tree = TaskTree(DEFINITION)
    outcomes = [local_outcome(tree, step) for step in SCRIPT]
    kinds = {outcome[0] for outcome in outcomes}
    assert kinds == {
        "ok",
        AlreadyClaimedError,
        InvalidRequestError,
        InvalidTransitionError,
        NotOwnerError,
        PreconditionError,
        UnknownNodeError,
    }
    assert {op for (op, _, _), o in zip(SCRIPT, outcomes, strict=True) if o[0] == "ok"} == set(OPS)
    assert tree.status("build") is Status.DONE


def test_client_behaves_like_the_local_tree(client: TaskTreeClient) -> None:
    tree = TaskTree(DEFINITION)
    assert client.snapshot() == normal(tree.snapshot())
    for step in SCRIPT:
        wording = step not in SCHEMA_REFUSED
        expected = local_outcome(tree, step, wording=wording)
        assert remote_outcome(client, step, wording=wording) == expected, step
        assert client.snapshot() == normal(tree.snapshot()), step
    assert client.version == tree.version
    for node in IDS:
        assert client.owner(node) == tree.owner(node)
        assert client.status(node) is tree.status(node)
        assert client.node(node)["id"] == node


def test_refusals_carry_the_error_codes(client: TaskTreeClient) -> None:
    client.claim("join_bases", "robot")
    cases: list[tuple[Callable[[], int], type[TaskTreeError]]] = [
        (lambda: client.claim("locate_blue", "human"), AlreadyClaimedError),
        (lambda: client.claim("nowhere", "human"), UnknownNodeError),
        (lambda: client.start("locate_blue", "human"), NotOwnerError),
        (lambda: client.start("push_blue", "robot"), PreconditionError),
        (lambda: client.fail("join_bases", "robot"), InvalidTransitionError),
        (lambda: client.apply("explode", "build", "robot"), InvalidRequestError),
    ]
    for call, kind in cases:
        with pytest.raises(kind) as caught:
            call()
        assert type(caught.value) is kind
        assert caught.value.code == kind.code
    assert client.version == 1


def test_client_node_lookup_of_an_unknown_node(client: TaskTreeClient) -> None:
    with pytest.raises(UnknownNodeError):
        client.node("nowhere")


@pytest.mark.parametrize(
    "step",
    [("claim", "", "robot"), ("claim", "n" * 129, "robot"), ("claim", "join_bases", "a" * 129)],
    ids=["empty-node", "long-node", "long-agent"],
)
def test_client_matches_the_local_tree_at_identifier_limits(
    client: TaskTreeClient, step: Step
) -> None:
    tree = TaskTree(DEFINITION)
    assert remote_outcome(client, step, wording=False) == local_outcome(tree, step, wording=False)


@settings(
    max_examples=50,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    st.lists(
        st.tuples(
            st.sampled_from([*OPS, "bogus"]),
            st.sampled_from([*IDS, "nowhere"]),
            st.sampled_from(["a", "b", "c", "  "]),
        ),
        max_size=25,
    )
)
def test_random_requests_through_the_client_equal_the_local_tree(steps: list[Step]) -> None:
    tree = TaskTree(DEFINITION)
    with tempfile.TemporaryDirectory() as folder:
        bus = InProcessBus()
        try:
            with serving(bus, Path(folder) / "t.taskdb", synchronous="NORMAL") as manager:
                client = TaskTreeClient(bus, timeout=DEADLINE)
                for step in steps:
                    wording = step[0] in OPS
                    expected = local_outcome(tree, step, wording=wording)
                    assert remote_outcome(client, step, wording=wording) == expected, step
                assert client.snapshot() == normal(tree.snapshot())
                assert manager.store.history() == [
                    (v, o, n, a) for v, (o, n, a) in enumerate(_accepted(steps), start=1)
                ]
        finally:
            bus.close()


def _accepted(steps: Sequence[Step]) -> list[Step]:
    tree = TaskTree(DEFINITION)
    return [step for step in steps if local_outcome(tree, step)[0] == "ok"]


# -- malformed requests -------------------------------------------------------------------

MALFORMED: list[tuple[bytes, str]] = [
    (b"not json", "not valid JSON"),
    (b"", "not valid JSON"),
    (b"\xff\xfe", "not valid JSON"),
    (b"[]", "`object`"),
    (b'{"op": "bogus", "node": "build", "agent": "a"}', "$.op"),
    (b'{"node": "build", "agent": "a"}', "`op`"),
    (b'{"op": "claim", "agent": "a"}', "`node`"),
    (b'{"op": "claim", "node": "build"}', "`agent`"),
    (b'{"op": "claim", "node": 7, "agent": "a"}', "$.node"),
    (b'{"op": "claim", "node": "build", "agent": ["a"]}', "$.agent"),
    (b'{"op": "claim", "node": "build", "agent": "a", "request_id": 1}', "$.request_id"),
    (b'{"op": "claim", "node": "build", "agent": "a", "admin": true}', "`admin`"),
    (b'{"op": "claim", "node": "build", "agent": ""}', "$.agent"),
    (encode({"op": "claim", "node": "x" * (1 << 20), "agent": "a"}), "exceeds the limit"),
]


@pytest.mark.parametrize(
    ("payload", "says"), MALFORMED, ids=[f"malformed{i}" for i in range(len(MALFORMED))]
)
def test_malformed_requests_are_refused_without_harm(
    bus: InProcessBus,
    client: TaskTreeClient,
    manager: TaskTreeManager,
    recorder: Recorder,
    payload: bytes,
    says: str,
) -> None:
    assert client.claim("place_top", "human") == 1
    recorder.wait_for_version(1)
    before = client.snapshot()
    reply = raw(bus, payload)
    assert reply["ok"] is False
    assert reply["code"] == "invalid_request"
    assert reply["version"] == 1
    assert says in reply["reason"]
    assert says in reply["error"]
    assert "expected" in reply["error"]
    assert "claim" in reply["error"]  # it lists what a request looks like
    assert manager.version == 1
    assert client.snapshot() == before
    assert manager.store.history() == [(1, "claim", "place_top", "human")]
    # ... and the manager keeps serving.
    assert client.claim("join_bases", "robot") == 2
    recorder.wait_for_version(2)
    assert [event["version"] for event in recorder.events] == [1, 2]


def test_malformed_get_requests_are_refused(bus: InProcessBus, client: TaskTreeClient) -> None:
    for payload in (b"junk", b'{"x": 1}', b"[]"):
        reply = json.loads(bus.call(GET, payload))
        assert reply["ok"] is False
        assert reply["error"]
        assert reply["snapshot"] == {}
    for payload in (b"", b"{}"):
        reply = json.loads(bus.call(GET, payload))
        assert reply["ok"] is True
        assert reply["snapshot"] == client.snapshot()


# -- events and state ---------------------------------------------------------------------


def test_events_number_every_change_once_in_order(
    client: TaskTreeClient, recorder: Recorder
) -> None:
    tree = TaskTree(DEFINITION)
    changes = []
    for step in SCRIPT:
        with suppress(TaskTreeError):
            changes.append(tree.apply(*step).to_dict())
        remote_outcome(client, step)
    recorder.wait_for_version(tree.version)
    assert [event["version"] for event in recorder.events] == list(range(1, tree.version + 1))
    assert recorder.events == normal(changes)


def test_state_snapshots_follow_the_tree(client: TaskTreeClient, recorder: Recorder) -> None:
    assert recorder.states == [client.snapshot()]  # published on start, at version 0
    assert recorder.states[0]["version"] == 0
    for step in SCRIPT[:12]:
        remote_outcome(client, step)
        version = client.version
        recorder.wait_for_version(version)
        assert recorder.states[-1] == client.snapshot()
    versions = [state["version"] for state in recorder.states]
    assert versions == sorted(set(versions))  # one per change, increasing


def test_refused_and_duplicate_requests_publish_nothing(
    bus: InProcessBus, client: TaskTreeClient, recorder: Recorder
) -> None:
    assert raw(bus, request("claim", "join_bases", "a", "once"))["ok"]
    assert raw(bus, request("claim", "join_bases", "a", "once"))["ok"]
    with pytest.raises(AlreadyClaimedError):
        client.claim("join_bases", "b")
    raw(bus, b"junk")
    assert client.claim("place_top", "b") == 2
    recorder.wait_for_version(2)
    assert [event["version"] for event in recorder.events] == [1, 2]
    assert [state["version"] for state in recorder.states] == [0, 1, 2]


# -- persistence --------------------------------------------------------------------------


def test_a_restarted_manager_resumes_at_the_same_version(bus: InProcessBus, db: Path) -> None:
    tree = TaskTree(DEFINITION)
    with serving(bus, db) as manager:
        client = TaskTreeClient(bus, timeout=DEADLINE)
        for step in SCRIPT[:20]:
            remote_outcome(client, step)
            local_outcome(tree, step)
        version, snapshot = client.version, client.snapshot()
        assert manager.version == version == tree.version
    with serving(bus, db) as manager:
        assert manager.version == version
        assert client.snapshot() == snapshot == normal(tree.snapshot())
        for step in SCRIPT[20:]:
            wording = step not in SCHEMA_REFUSED
            expected = local_outcome(tree, step, wording=wording)
            assert remote_outcome(client, step, wording=wording) == expected, step
        assert client.snapshot() == normal(tree.snapshot())
    fresh_bus = InProcessBus()
    try:
        with serving(fresh_bus, db):
            again = TaskTreeClient(fresh_bus, timeout=DEADLINE)
            assert again.snapshot() == normal(tree.snapshot())
    finally:
        fresh_bus.close()


def test_a_store_of_another_definition_is_refused(bus: InProcessBus, db: Path) -> None:
    with serving(bus, db):
        TaskTreeClient(bus, timeout=DEADLINE).claim("join_bases", "robot")
    document = DEFINITION.to_dict()
    document["root"]["children"][0]["name"] = "Join the Bases Differently"
    other = parse_definition(document)
    store = TaskStore(db)
    try:
        with pytest.raises(StoreError, match="different definition"):
            TaskTreeManager(other, store, bus)
    finally:
        store.close()
    with serving(bus, db) as manager:  # the file is untouched
        assert manager.version == 1


@pytest.mark.parametrize(
    ("row", "says"),
    [
        ((2, "claim", "locate_blue", "human"), "does not replay"),
        ((3, "claim", "place_top", "human"), "gap"),
    ],
)
def test_a_tampered_log_is_refused(
    bus: InProcessBus, db: Path, row: tuple[int, str, str, str], says: str
) -> None:
    with serving(bus, db):
        TaskTreeClient(bus, timeout=DEADLINE).claim("join_bases", "robot")
    with sqlite3.connect(db) as connection:
        connection.execute("INSERT INTO changes VALUES (?, ?, ?, ?, NULL, 0)", row)
    connection.close()
    store = TaskStore(db)
    try:
        with pytest.raises(StoreError, match=says):
            TaskTreeManager(DEFINITION, store, bus)
    finally:
        store.close()


def test_starting_twice_is_refused(manager: TaskTreeManager) -> None:
    with pytest.raises(RuntimeError, match="already running"):
        manager.start()


# -- idempotent retries -------------------------------------------------------------------


def test_a_repeated_request_id_applies_once(
    bus: InProcessBus, db: Path, recorder: Recorder
) -> None:
    claim = request("claim", "join_bases", "robot", request_id="retry-1")
    with serving(bus, db) as manager:
        first = raw(bus, claim)
        second = raw(bus, claim)
        assert first["ok"] is second["ok"] is True
        assert first["version"] == second["version"] == 1
        assert manager.version == 1
        assert manager.store.history() == [(1, "claim", "join_bases", "robot")]
        client = TaskTreeClient(bus, timeout=DEADLINE)
        assert client.apply("claim", "place_top", "human", request_id="retry-2") == 2
        assert client.apply("claim", "place_top", "human", request_id="retry-2") == 2
    with serving(bus, db) as manager:  # also across a restart
        third = raw(bus, claim)
        assert third["ok"] is True
        assert third["version"] == 1
        assert manager.version == 2
        assert len(manager.store.history()) == 2
    recorder.wait_for_version(2)
    assert [event["version"] for event in recorder.events] == [1, 2]


def test_a_refused_request_id_may_be_retried(bus: InProcessBus, client: TaskTreeClient) -> None:
    client.claim("join_bases", "robot")
    assert raw(bus, request("claim", "join_bases", "human", "r"))["code"] == "already_claimed"
    client.release("join_bases", "robot")
    retry = raw(bus, request("claim", "join_bases", "human", "r"))
    assert retry["ok"] is True
    assert retry["version"] == 3
    assert client.owner("join_bases") == "human"


# -- store failures -----------------------------------------------------------------------


def fail_appends(monkeypatch: pytest.MonkeyPatch, store: TaskStore, times: int = 1) -> list[int]:
    """Make the next ``times`` appends of ``store`` fail; returns the log of append sizes."""
    real = store.append
    calls: list[int] = []

    def append(changes: Any) -> None:
        calls.append(len(changes))
        if len(calls) <= times:
            raise sqlite3.OperationalError("disk I/O error")
        real(changes)

    monkeypatch.setattr(store, "append", append)
    return calls


def test_a_store_failure_is_not_acknowledged(
    bus: InProcessBus, db: Path, recorder: Recorder, monkeypatch: pytest.MonkeyPatch
) -> None:
    with serving(bus, db) as manager:
        client = TaskTreeClient(bus, timeout=DEADLINE)
        client.claim("place_top", "human")
        recorder.wait_for_version(1)
        before = client.snapshot()
        calls = fail_appends(monkeypatch, manager.store)
        reply = raw(bus, request("claim", "join_bases", "robot", request_id="r1"))
        assert reply["ok"] is False
        assert reply["code"] == "not_persisted"
        assert "disk I/O error" in reply["error"]
        assert reply["version"] == 1
        assert calls == [1]
        assert manager.version == 1
        assert client.snapshot() == before
        assert client.owner("join_bases") is None
        # The next request works, and the same request id is not taken as already applied.
        retry = raw(bus, request("claim", "join_bases", "robot", request_id="r1"))
        assert retry["ok"] is True
        assert retry["version"] == 2
        assert client.owner("join_bases") == "robot"
    with serving(bus, db) as manager:
        assert manager.version == 2
        assert manager.store.history() == [
            (1, "claim", "place_top", "human"),
            (2, "claim", "join_bases", "robot"),
        ]
    recorder.wait_for_version(2)
    assert [event["version"] for event in recorder.events] == [1, 2]


def test_an_unpersisted_change_is_gone_after_a_restart(
    bus: InProcessBus, db: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with serving(bus, db) as manager:
        fail_appends(monkeypatch, manager.store)
        assert raw(bus, request("claim", "join_bases", "robot"))["code"] == "not_persisted"
    with serving(bus, db) as manager:
        assert manager.version == 0
        assert TaskTreeClient(bus, timeout=DEADLINE).snapshot() == normal(
            TaskTree(DEFINITION).snapshot()
        )


def test_refusals_in_a_failed_batch_do_not_cite_rolled_back_changes(
    bus: InProcessBus, manager: TaskTreeManager, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = manager.store.append
    gate = threading.Event()
    calls: list[int] = []

    def append(changes: Any) -> None:
        calls.append(len(changes))
        if len(calls) == 1:
            gate.wait(DEADLINE)  # hold the worker so the next two requests share a batch
        elif len(calls) == 2:
            raise sqlite3.OperationalError("disk I/O error")
        real(changes)

    monkeypatch.setattr(manager.store, "append", append)
    replies: dict[str, dict[str, Any]] = {}

    def send(name: str, payload: bytes) -> None:
        replies[name] = raw(bus, payload)

    threads = [threading.Thread(target=send, args=("first", request("claim", "place_top", "x")))]
    threads[0].start()
    wait_until(lambda: calls == [1], "the first batch to reach the store")

    def queue(agent: str, queued: int) -> None:
        thread = threading.Thread(target=send, args=(agent, request("claim", "join_bases", agent)))
        threads.append(thread)
        thread.start()
        wait_until(lambda: manager._queue.qsize() == queued, f"{queued} queued request(s)")

    queue("a", 1)  # in arrival order: a's claim is accepted in memory, b's refused because of it
    queue("b", 2)
    gate.set()
    for thread in threads:
        thread.join(DEADLINE)
    assert calls[:2] == [1, 1]
    assert replies["first"]["ok"] is True
    assert replies["a"]["code"] == "not_persisted"
    persisted = manager.version
    assert persisted == 1
    # b was refused because of a's claim, which was never persisted.
    assert replies["b"]["code"] != "already_claimed"
    assert replies["b"]["version"] <= persisted or replies["b"]["ok"]


# -- concurrency --------------------------------------------------------------------------


def test_racing_claims_have_one_winner_per_role(
    bus: InProcessBus, client: TaskTreeClient, recorder: Recorder
) -> None:
    barrier = threading.Barrier(16)
    results: dict[str, tuple[str, str | int]] = {}

    def claim(agent: str, role: str) -> None:
        barrier.wait(DEADLINE)
        try:
            results[agent] = (role, TaskTreeClient(bus, timeout=DEADLINE).claim(role, agent))
        except AlreadyClaimedError:
            results[agent] = (role, "refused")

    threads = [threading.Thread(target=claim, args=(f"agent{i}", ROLES[i % 2])) for i in range(16)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(DEADLINE)
    assert len(results) == 16  # nobody got another error
    winners = {role: a for a, (role, outcome) in results.items() if outcome != "refused"}
    assert sorted(role for role, outcome in results.values() if outcome != "refused") == ROLES
    assert sorted(o for _, o in results.values() if o != "refused") == [1, 2]  # type: ignore[type-var]
    for role, agent in winners.items():
        assert client.owner(role) == agent
    recorder.wait_for_version(2)
    assert [event["version"] for event in recorder.events] == [1, 2]


def test_concurrent_random_requests_are_serialised(
    bus: InProcessBus, manager: TaskTreeManager, recorder: Recorder
) -> None:
    def agent_loop(agent: str, seed: int) -> None:
        rng = random.Random(seed)
        client = TaskTreeClient(bus, timeout=DEADLINE)
        for _ in range(25):
            with suppress(TaskTreeError):
                client.apply(rng.choice(OPS), rng.choice(IDS), agent)

    threads = [threading.Thread(target=agent_loop, args=(f"a{i}", i)) for i in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(30)
    history = manager.store.history()
    replay = TaskTree(DEFINITION)
    for version, op, node, agent in history:
        assert replay.apply(op, node, agent).version == version
    snapshot = TaskTreeClient(bus, timeout=DEADLINE).snapshot()
    assert snapshot == normal(replay.snapshot())
    recorder.wait_for_version(replay.version)
    assert [event["version"] for event in recorder.events] == list(range(1, replay.version + 1))
    assert recorder.states[-1] == snapshot


def test_the_log_can_be_read_while_the_manager_holds_the_database(
    client: TaskTreeClient, manager: TaskTreeManager, db: Path
) -> None:
    from cobench.runtime.tasktree.store import StoreError, TaskStore, read_history

    client.claim("join_bases", "robot")
    client.claim("place_top", "human")
    assert read_history(db) == manager.store.history()
    assert [row[0] for row in read_history(db)] == [1, 2]
    with pytest.raises(StoreError, match="another task tree manager"):
        TaskStore(db)
