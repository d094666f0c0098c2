"""Per-agent authentication: keys, signatures and the authenticator on their own, then the
task tree manager with an authenticator and signing clients over an in-process bus.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cobench.runtime import InProcessBus
from cobench.runtime.auth import (
    AgentAuthenticator,
    AuthenticationError,
    agent_key,
    check_key,
    check_secret,
    parse_agent_keys,
    sign,
    signed_bytes,
)
from cobench.runtime.codec import decode, encode
from cobench.runtime.tasktree import ADJUST, AdjustRequest, TaskStore, TaskTreeClient
from cobench.runtime.tasktree.client import UnauthenticatedError, sign_request
from cobench.runtime.tasktree.manager import TaskTreeManager
from cobench.tasks import AlreadyClaimedError, load_task_definition

SECRET = "agents-secret-for-tests"
TRANSPORT_TOKEN = "transport-token-for-tests"  # what every node on the bus holds
NOW = 1_700_000_000.0
WINDOW = 60.0
DEADLINE = 5.0
DEFINITION = load_task_definition("construction")


class Clock:
    """A wall clock the test sets."""

    def __init__(self, now: float = NOW) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


def signed(
    agent: str = "robot",
    *,
    key: str | None = None,
    op: str = "claim",
    node: str = "join_bases",
    request_id: str = "r1",
    issued: float = NOW,
) -> AdjustRequest:
    request = AdjustRequest(op=op, node=node, agent=agent, request_id=request_id)  # type: ignore[arg-type]
    return sign_request(request, key or agent_key(SECRET, agent), issued=issued)


def refusal(authenticator: AgentAuthenticator, request: AdjustRequest) -> AuthenticationError:
    with pytest.raises(AuthenticationError) as caught:
        authenticator.check(request)
    return caught.value


# -- keys ---------------------------------------------------------------------------------

agents = st.text(st.characters(blacklist_categories=("Cs", "Cc")), min_size=1, max_size=128)


def test_an_agent_key_is_64_hex_digits_and_the_same_every_time() -> None:
    key = agent_key(SECRET, "robot")
    assert key == agent_key(SECRET, "robot")
    assert check_key(key) == key
    assert len(key) == 64
    assert set(key) <= set("0123456789abcdef")


@given(agents, agents)
def test_keys_of_different_agents_differ(a: str, b: str) -> None:
    assert (agent_key(SECRET, a) == agent_key(SECRET, b)) == (a == b)


def test_keys_of_different_deployments_differ() -> None:
    assert agent_key(SECRET, "robot") != agent_key(SECRET + "x", "robot")


def test_no_key_without_a_secret_or_an_agent() -> None:
    with pytest.raises(ValueError, match="agents' secret"):
        agent_key("", "robot")
    with pytest.raises(ValueError, match="agent id"):
        agent_key(SECRET, "")


@pytest.mark.parametrize("bad", ["", "abc", SECRET, "G" * 64, agent_key(SECRET, "r").upper()])
def test_something_that_is_not_a_key_is_refused_saying_what_a_key_is(bad: str) -> None:
    with pytest.raises(ValueError, match=r"64 lowercase hex digits.*cobench agent-key robot"):
        check_key(bad, "robot")


# -- the agents' secret -------------------------------------------------------------------


def test_a_usable_secret_passes_with_or_without_a_transport_token() -> None:
    assert check_secret(SECRET) == SECRET
    assert check_secret(SECRET, TRANSPORT_TOKEN) == SECRET


@pytest.mark.parametrize("bad", ["", "short", "has a space in it", "tab\there-and-more", "x" * 257])
def test_a_secret_is_held_to_the_rules_of_a_token(bad: str) -> None:
    with pytest.raises(ValueError, match=r"agents' secret \(--auth-secret.*8 to 256 printable"):
        check_secret(bad)


def test_the_transport_token_is_refused_as_the_secret() -> None:
    with pytest.raises(ValueError, match=r"must differ from the transport token.*every node"):
        check_secret(TRANSPORT_TOKEN, TRANSPORT_TOKEN)


# -- the gateway's AGENT=KEY entries ------------------------------------------------------


def test_agent_key_entries_parse_to_a_mapping() -> None:
    human, visitor = agent_key(SECRET, "human"), agent_key(SECRET, "visitor")
    entries = [f"human={human}", f" visitor = {visitor} "]
    assert parse_agent_keys(entries) == {"human": human, "visitor": visitor}
    assert parse_agent_keys([]) == {}


@pytest.mark.parametrize(
    ("entries", "expected"),
    [
        (["human"], r"--agent-key entry 1 is not AGENT=KEY"),
        ([f"={agent_key(SECRET, 'human')}"], r"--agent-key entry 1 is not AGENT=KEY"),
        ([""], r"--agent-key entry 1 is not AGENT=KEY"),
        (["human=abc"], r"--agent-key entry 1 \(agent 'human'\): .*64 lowercase hex digits"),
        (["human="], r"entry 1 \(agent 'human'\): .*64 lowercase hex digits"),
        (
            [f"human={agent_key(SECRET, 'human')}", f"human={agent_key(SECRET, 'robot')}"],
            r"entry 2 \(agent 'human'\): agent 'human' is given a key twice",
        ),
    ],
)
def test_a_malformed_entry_is_refused_naming_it(entries: list[str], expected: str) -> None:
    with pytest.raises(ValueError, match=expected) as caught:
        parse_agent_keys(entries)
    for entry in entries:  # named by position and agent, never by its key
        key = entry.partition("=")[2].strip()
        if len(key) > 3:
            assert key not in str(caught.value)


def test_a_malformed_entry_is_named_by_its_source() -> None:
    with pytest.raises(ValueError, match=r"^\$COBENCH_GATEWAY_KEYS entry 2 is not AGENT=KEY"):
        parse_agent_keys([f"human={agent_key(SECRET, 'human')}", "robot"], "$COBENCH_GATEWAY_KEYS")


# -- signatures ---------------------------------------------------------------------------

requests = st.builds(
    lambda op, node, agent, request_id, issued: AdjustRequest(
        op=op, node=node, agent=agent, request_id=request_id, issued=issued
    ),
    st.sampled_from(["claim", "release", "start", "complete", "fail"]),
    st.text(max_size=40),
    agents,
    st.text(min_size=1, max_size=128),
    st.floats(NOW - WINDOW + 1.0, NOW + WINDOW - 1.0),
)

CHANGES = {
    "op": lambda r: "release" if r.op != "release" else "claim",
    "node": lambda r: r.node + "x",
    "agent": lambda r: r.agent + "x",
    "request_id": lambda r: r.request_id + "x",
    "issued": lambda r: r.issued + (0.001 if r.issued < NOW else -0.001),
}


@given(requests)
def test_a_signature_verifies_with_its_agents_key(request: AdjustRequest) -> None:
    authenticator = AgentAuthenticator(SECRET, clock=Clock())
    mac = sign(agent_key(SECRET, request.agent), request)
    authenticator.check(msgspec.structs.replace(request, mac=mac))


@given(requests, st.sampled_from(sorted(CHANGES)))
def test_any_change_of_a_signed_field_fails(request: AdjustRequest, field: str) -> None:
    authenticator = AgentAuthenticator(SECRET, clock=Clock())
    mac = sign(agent_key(SECRET, request.agent), request)
    changed = msgspec.structs.replace(request, mac=mac, **{field: CHANGES[field](request)})
    assert refusal(authenticator, changed).kind == "signature"


@given(requests, agents)
def test_a_signature_with_another_agents_key_fails(request: AdjustRequest, other: str) -> None:
    authenticator = AgentAuthenticator(SECRET, clock=Clock())
    mac = sign(agent_key(SECRET, other), request)
    forged = msgspec.structs.replace(request, mac=mac)
    if other == request.agent:
        authenticator.check(forged)
    else:
        error = refusal(authenticator, forged)
        assert error.kind == "signature"
        assert "wrong agent key" in str(error)
        assert f"cobench agent-key {request.agent}" in str(error)


@given(requests, st.integers(0, 63), st.sampled_from("0123456789abcdef"))
def test_a_tampered_mac_fails(request: AdjustRequest, position: int, digit: str) -> None:
    authenticator = AgentAuthenticator(SECRET, clock=Clock())
    mac = sign(agent_key(SECRET, request.agent), request)
    tampered = mac[:position] + digit + mac[position + 1 :]
    result = msgspec.structs.replace(request, mac=tampered)
    if tampered == mac:
        authenticator.check(result)
    else:
        assert refusal(authenticator, result).kind == "signature"


@given(requests)
def test_a_signature_survives_the_trip_through_json(request: AdjustRequest) -> None:
    authenticator = AgentAuthenticator(SECRET, clock=Clock())
    mac = sign(agent_key(SECRET, request.agent), request)
    authenticator.check(decode(encode(msgspec.structs.replace(request, mac=mac)), AdjustRequest))


def test_an_integer_issued_time_signs_as_the_same_float() -> None:
    as_float = AdjustRequest(op="claim", node="n", agent="a", request_id="r", issued=5.0)
    from_json = decode(
        b'{"op":"claim","node":"n","agent":"a","request_id":"r","issued":5}', AdjustRequest
    )
    assert signed_bytes(as_float) == signed_bytes(from_json)


def test_a_truncated_or_lengthened_mac_fails() -> None:
    authenticator = AgentAuthenticator(SECRET, clock=Clock())
    request = signed()
    assert request.mac is not None
    for mac in (request.mac[:-1], request.mac + "0", "0"):
        assert refusal(authenticator, msgspec.structs.replace(request, mac=mac)).kind == "signature"


@pytest.mark.parametrize(
    ("missing", "fields"),
    [
        ("mac", {"mac": None}),
        ("issued", {"issued": None, "mac": None}),
        ("request_id", {"request_id": None}),
    ],
)
def test_a_request_without_a_signature_is_refused_naming_what_is_missing(
    missing: str, fields: dict[str, Any]
) -> None:
    authenticator = AgentAuthenticator(SECRET, clock=Clock())
    error = refusal(authenticator, msgspec.structs.replace(signed(), **fields))
    assert error.kind == "missing"
    assert str(error).startswith("missing signature")
    assert missing in str(error).split(";")[0]
    assert "cobench agent-key" in str(error)


# -- the window ---------------------------------------------------------------------------


@pytest.mark.parametrize("offset", [-WINDOW + 0.001, -1.0, 0.0, 1.0, WINDOW])
def test_a_request_within_the_window_is_accepted(offset: float) -> None:
    AgentAuthenticator(SECRET, window=WINDOW, clock=Clock()).check(signed(issued=NOW + offset))


@given(st.floats(WINDOW + 1e-3, 1e9) | st.floats(-1e9, -WINDOW))
def test_a_request_issued_too_far_from_now_is_refused(offset: float) -> None:
    authenticator = AgentAuthenticator(SECRET, window=WINDOW, clock=Clock())
    error = refusal(authenticator, signed(issued=NOW + offset))
    assert error.kind == "window"
    assert "issued too far from now" in str(error)
    assert f"within {WINDOW:g} s" in str(error)


def test_the_window_does_not_move_back_with_the_clock() -> None:
    clock = Clock()
    authenticator = AgentAuthenticator(SECRET, window=WINDOW, clock=clock)
    authenticator.check(signed(issued=NOW))
    clock.now = NOW - 50.0  # the wall clock is set back
    assert refusal(authenticator, signed(request_id="r2", issued=NOW - WINDOW - 1)).kind == "window"
    authenticator.check(signed(request_id="r3", issued=NOW - 50.0))


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="agents' secret"):
        AgentAuthenticator("")
    with pytest.raises(ValueError, match="window"):
        AgentAuthenticator(SECRET, window=0.0)
    with pytest.raises(ValueError, match="max_refused"):
        AgentAuthenticator(SECRET, max_refused=0)


# -- replays ------------------------------------------------------------------------------


def test_a_refused_request_sent_again_is_refused_as_a_replay() -> None:
    authenticator = AgentAuthenticator(SECRET, clock=Clock())
    request = signed()
    authenticator.check(request)
    authenticator.refused(request, "already_claimed")
    error = refusal(authenticator, request)
    assert error.kind == "replay"
    assert str(error).startswith("replay of a refused request")
    assert "'r1'" in str(error)
    assert "already_claimed" in str(error)
    # Re-signing the same id is a replay too: ids of refused requests are used up.
    assert refusal(authenticator, signed(issued=NOW + 1.0)).kind == "replay"
    authenticator.check(signed(request_id="r2"))


def test_refusals_are_forgotten_once_out_of_the_window() -> None:
    clock = Clock()
    authenticator = AgentAuthenticator(SECRET, window=WINDOW, clock=clock)
    request = signed()
    authenticator.refused(request, "already_claimed")
    assert authenticator.remembered == 1
    clock.now = NOW + WINDOW + 1.0
    assert refusal(authenticator, request).kind == "window"  # too old, still refused
    assert authenticator.remembered == 0


def test_a_full_record_forgets_the_oldest_and_refuses_anything_as_old() -> None:
    clock = Clock()
    authenticator = AgentAuthenticator(SECRET, window=WINDOW, clock=clock, max_refused=2)
    old = [signed(request_id=f"r{k}", issued=NOW - 10.0 + k) for k in range(3)]
    for request in old:
        authenticator.refused(request, "not_owner")
    assert authenticator.remembered == 2
    # r0 was forgotten, yet its replay is still refused: it is no later than what was dropped.
    error = refusal(authenticator, old[0])
    assert error.kind == "window"
    assert "had to forget" in str(error)
    assert refusal(authenticator, old[1]).kind == "replay"
    assert refusal(authenticator, old[2]).kind == "replay"
    authenticator.check(signed(request_id="fresh", issued=NOW))


def test_a_forgotten_refusal_may_be_sent_again() -> None:
    authenticator = AgentAuthenticator(SECRET, clock=Clock())
    request = signed()
    authenticator.refused(request, "already_claimed")
    authenticator.forget(["r1"])
    authenticator.check(request)


# -- the manager with an authenticator ----------------------------------------------------


@pytest.fixture
def bus() -> Iterator[InProcessBus]:
    bus = InProcessBus()
    try:
        yield bus
    finally:
        bus.close()


@pytest.fixture
def store(tmp_path: Path) -> Iterator[TaskStore]:
    store = TaskStore(tmp_path / "auth.taskdb")
    try:
        yield store
    finally:
        store.close()


@pytest.fixture
def manager(bus: InProcessBus, store: TaskStore) -> Iterator[TaskTreeManager]:
    authenticator = AgentAuthenticator(SECRET, window=WINDOW)
    with TaskTreeManager(DEFINITION, store, bus, authenticator=authenticator) as manager:
        yield manager


def client(bus: InProcessBus, **keys: str) -> TaskTreeClient:
    return TaskTreeClient(bus, timeout=DEADLINE, keys=keys)


def call(bus: InProcessBus, request: AdjustRequest) -> dict[str, Any]:
    reply: dict[str, Any] = json.loads(bus.call(ADJUST, encode(request), DEADLINE))
    return reply


def fresh(agent: str, op: str = "claim", node: str = "join_bases", **options: Any) -> AdjustRequest:
    return signed(agent, op=op, node=node, issued=time.time(), **options)


def test_an_agent_acts_with_its_own_key(bus: InProcessBus, manager: TaskTreeManager) -> None:
    robot = client(bus, robot=agent_key(SECRET, "robot"))
    assert robot.claim("join_bases", "robot") == 1
    assert robot.owner("join_bases") == "robot"
    assert manager.store.history() == [(1, "claim", "join_bases", "robot")]


def test_one_agents_key_cannot_act_as_another(bus: InProcessBus, manager: TaskTreeManager) -> None:
    before = manager.snapshot()
    impostor = client(bus, human=agent_key(SECRET, "robot"))  # the robot's key, claiming human
    with pytest.raises(UnauthenticatedError, match="wrong agent key") as caught:
        impostor.claim("place_top", "human")
    assert caught.value.code == "unauthenticated"
    assert caught.value.agent == "human"
    assert manager.version == 0
    assert manager.snapshot() == before
    assert manager.store.history() == []


def test_a_key_from_another_deployment_is_refused(
    bus: InProcessBus, manager: TaskTreeManager
) -> None:
    with pytest.raises(UnauthenticatedError, match="wrong agent key"):
        client(bus, robot=agent_key("another-secret", "robot")).claim("join_bases", "robot")
    assert manager.version == 0


@pytest.mark.parametrize("agent", ["robot", "human"])
def test_a_process_holding_only_the_transport_token_cannot_sign_as_an_agent(
    bus: InProcessBus, manager: TaskTreeManager, agent: str
) -> None:
    # All such a process can derive is a key from the token: not the agent's key, since the
    # manager's agents' secret is another one.
    before = manager.snapshot()
    forger = client(bus, **{agent: agent_key(TRANSPORT_TOKEN, agent)})
    with pytest.raises(UnauthenticatedError, match="wrong agent key") as caught:
        forger.claim("join_bases", agent)
    assert caught.value.agent == agent
    assert manager.version == 0
    assert manager.snapshot() == before
    assert manager.store.history() == []


def test_an_unsigned_request_is_refused(bus: InProcessBus, manager: TaskTreeManager) -> None:
    with pytest.raises(UnauthenticatedError, match="missing signature"):
        TaskTreeClient(bus, timeout=DEADLINE).claim("join_bases", "robot")
    reply = json.loads(
        bus.call(ADJUST, b'{"op": "claim", "node": "join_bases", "agent": "robot"}', DEADLINE)
    )
    assert reply["ok"] is False
    assert reply["code"] == "unauthenticated"
    assert "request_id" in reply["reason"]
    assert "mac" in reply["reason"]
    assert reply["error"].startswith("claim 'join_bases' by agent 'robot' refused: missing")
    nowhere = call(bus, AdjustRequest(op="claim", node="nowhere", agent="robot", request_id="x"))
    assert nowhere["code"] == "unauthenticated"  # checked before the tree sees it
    assert manager.version == 0
    assert manager.store.history() == []


def test_a_stale_request_is_refused(bus: InProcessBus, manager: TaskTreeManager) -> None:
    reply = call(bus, signed("robot", issued=time.time() - 2 * WINDOW))
    assert reply["code"] == "unauthenticated"
    assert "issued too far from now" in reply["reason"]
    assert manager.version == 0


def test_a_client_refuses_an_agent_it_has_no_key_for_before_sending(bus: InProcessBus) -> None:
    robot = client(bus, robot=agent_key(SECRET, "robot"))  # no manager: sending would fail
    with pytest.raises(ValueError, match=r"no key for agent 'human' \(it signs for 'robot'\)"):
        robot.claim("place_top", "human")
    assert robot.agents == frozenset({"robot"})


def test_a_client_refuses_a_malformed_key() -> None:
    with pytest.raises(ValueError, match="agent key of agent 'robot'"):
        TaskTreeClient(InProcessBus(), keys={"robot": SECRET})


def test_a_replayed_accepted_request_changes_nothing(
    bus: InProcessBus, manager: TaskTreeManager
) -> None:
    request = fresh("robot")
    first = call(bus, request)
    assert first["ok"] is True
    assert first["version"] == 1
    again = call(bus, request)
    assert again["ok"] is True
    assert again["version"] == 1
    assert manager.version == 1
    assert manager.store.history() == [(1, "claim", "join_bases", "robot")]


def test_a_replayed_refused_request_is_refused_as_a_replay(
    bus: InProcessBus, manager: TaskTreeManager
) -> None:
    robot = client(bus, robot=agent_key(SECRET, "robot"))
    robot.claim("join_bases", "robot")
    captured = fresh("human")  # the human asks for join_bases while the robot holds it
    refused = call(bus, captured)
    assert refused["code"] == AlreadyClaimedError.code
    robot.release("join_bases", "robot")
    version = manager.version
    replay = call(bus, captured)  # now the tree would take it: the replay must not
    assert replay["ok"] is False
    assert replay["code"] == "unauthenticated"
    assert replay["reason"].startswith("replay of a refused request")
    assert manager.version == version
    assert robot.owner("join_bases") is None


def test_a_request_refused_because_it_was_not_persisted_may_be_retried(
    bus: InProcessBus, manager: TaskTreeManager, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = manager.store.append
    failures = [sqlite3.OperationalError("disk I/O error")]

    def append(changes: Any) -> None:
        if failures:
            raise failures.pop()
        real(changes)

    robot = client(bus, robot=agent_key(SECRET, "robot"))
    robot.claim("join_bases", "robot")
    request = fresh("human")  # refused by the tree, in a batch that is not persisted
    monkeypatch.setattr(manager.store, "append", append)
    assert call(bus, request)["code"] == "not_persisted"
    assert call(bus, request)["code"] == AlreadyClaimedError.code  # a retry, not a replay
    assert call(bus, request)["reason"].startswith("replay of a refused request")


def test_a_manager_without_authentication_ignores_signatures(
    bus: InProcessBus, store: TaskStore
) -> None:
    with TaskTreeManager(DEFINITION, store, bus) as manager:
        assert TaskTreeClient(bus, timeout=DEADLINE).claim("join_bases", "robot") == 1
        wrong = client(bus, human=agent_key("nobody's-secret", "human"))
        assert wrong.claim("place_top", "human") == 2
        assert manager.version == 2


def test_an_unsigned_request_encodes_as_it_always_did() -> None:
    request = AdjustRequest(op="claim", node="n", agent="a", request_id="r")
    assert json.loads(encode(request)) == {
        "op": "claim",
        "node": "n",
        "agent": "a",
        "request_id": "r",
    }
