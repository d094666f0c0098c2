"""Fuzzing the task tree service: garbage bytes, wrong types, unknown nodes and agents, huge
strings on ``/task_tree/adjust`` and ``/task_tree/get``. Each gets an error reply on one line,
the persisted snapshot (version and content) is unchanged, and a valid request afterwards is
served: in process, and over Zenoh on loopback.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from prochelpers import free_port

from cobench.runtime import InProcessBus
from cobench.runtime.bus import Bus
from cobench.runtime.tasktree import ADJUST, GET, TaskStore, TaskTreeManager
from cobench.runtime.tasktree.messages import MAX_REQUEST_BYTES
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions
from cobench.tasks import load_task_definition

DEFINITION = load_task_definition("construction")
NODES = list(DEFINITION.ids)

JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner),
    max_leaves=10,
)
AGENTS = st.text(min_size=1, max_size=20).filter(lambda a: a.isprintable())
BAD_AGENTS = (
    st.just("")
    | st.just("a" * 129)
    | st.text(alphabet="\x00\n\x1f\x7f", min_size=1, max_size=4)
    | JSON.filter(lambda v: not isinstance(v, str))
)


def request(**fields: Any) -> bytes:
    return json.dumps(fields).encode()


# Well-formed or not, every one of these is refused at version 0 (nobody owns anything yet).
REFUSED = st.one_of(
    st.binary(max_size=200),
    JSON.map(lambda v: json.dumps(v).encode()),
    st.builds(  # an op on a node nobody owns
        lambda op, node, agent: request(op=op, node=node, agent=agent),
        st.sampled_from(["release", "start", "complete", "fail"]),
        st.sampled_from(NODES) | st.text(max_size=30),
        AGENTS,
    ),
    st.builds(  # a claim of a node the task does not have
        lambda node, agent: request(op="claim", node=node, agent=agent),
        st.text(max_size=40).filter(lambda n: n not in NODES) | st.just("x" * 15_000),
        AGENTS,
    ),
    st.builds(  # an agent id that is not one
        lambda node, agent: request(op="claim", node=node, agent=agent),
        st.sampled_from(NODES),
        BAD_AGENTS,
    ),
    st.builds(  # wrong types and extra fields
        lambda fields: request(**fields),
        st.fixed_dictionaries(
            {"op": JSON | st.sampled_from(["CLAIM", "grab", ""])},
            optional={"node": JSON, "agent": JSON, "request_id": JSON, "sudo": JSON},
        ),
    ),
    st.integers(1, 3).map(lambda k: b"[" * (k * 40_000)),  # deep, over the size limit
    st.just(b"[" * 5000 + b"]" * 5000),
)
BAD_GETS = st.one_of(
    st.binary(min_size=1, max_size=100).filter(lambda b: b.strip() not in (b"{}", b"")),
    JSON.filter(lambda v: v != {}).map(lambda v: json.dumps(v).encode()),
    st.just(b"{" * (MAX_REQUEST_BYTES + 1)),
)


def assert_error_reply(reply: dict[str, Any]) -> None:
    assert reply["ok"] is False
    assert reply["version"] == 0
    assert isinstance(reply["error"], str)
    assert reply["error"].strip()
    assert "\n" not in reply["error"]


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Bus, TaskTreeManager]]:
    bus = InProcessBus()
    store = TaskStore(tmp_path_factory.mktemp("tasktree") / "fuzz.taskdb")
    with TaskTreeManager(DEFINITION, store, bus) as manager:
        yield bus, manager
    store.close()
    bus.close()


@settings(derandomize=True, database=None, max_examples=300, deadline=None)
@given(payload=REFUSED)
def test_a_bad_adjust_request_is_refused_and_changes_nothing(
    served: tuple[Bus, TaskTreeManager], payload: bytes
) -> None:
    bus, manager = served
    before = manager.snapshot()
    reply = json.loads(bus.call(ADJUST, payload, timeout=5.0))
    assert_error_reply(reply)
    assert reply["code"] in ("invalid_request", "unknown_node", "not_owner"), reply
    assert manager.snapshot() == before
    assert manager.version == 0
    assert manager.store.open_tree(DEFINITION).version == 0  # nothing persisted


@settings(derandomize=True, database=None, max_examples=100, deadline=None)
@given(payload=BAD_GETS)
def test_a_bad_get_request_is_refused(served: tuple[Bus, TaskTreeManager], payload: bytes) -> None:
    bus, _ = served
    assert_error_reply(json.loads(bus.call(GET, payload, timeout=5.0)))


def test_after_the_fuzz_a_valid_request_is_served(served: tuple[Bus, TaskTreeManager]) -> None:
    bus, manager = served
    reply = json.loads(bus.call(ADJUST, request(op="claim", node="join_bases", agent="robot")))
    assert reply == {"ok": True, "error": "", "version": 1, "code": "", "reason": ""}
    got = json.loads(bus.call(GET, b"{}"))
    assert got["version"] == 1
    assert got["snapshot"] == manager.snapshot()


def test_bad_requests_over_zenoh_on_loopback_are_refused_and_the_service_goes_on(
    tmp_path: Path,
) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    store = TaskStore(tmp_path / "zenoh.taskdb")
    try:
        with (
            ZenohBus(ZenohOptions(listen=(endpoint,))) as server_bus,
            TaskTreeManager(DEFINITION, store, server_bus) as manager,
            ZenohBus(ZenohOptions(connect=(endpoint,))) as bus,
        ):

            @settings(derandomize=True, database=None, max_examples=60, deadline=None)
            @given(payload=REFUSED)
            def refused(payload: bytes) -> None:
                assert_error_reply(json.loads(bus.call(ADJUST, payload, timeout=5.0)))

            refused()
            assert manager.version == 0
            claim = request(op="claim", node="place_top", agent="h")
            reply = json.loads(bus.call(ADJUST, claim))
            assert (reply["ok"], reply["version"]) == (True, 1)
    finally:
        store.close()  # a failure above must not leave the database's lock file open
