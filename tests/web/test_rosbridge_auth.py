"""The rosbridge gateway in front of a task tree manager that authenticates agents: with agent
keys it signs its web users' adjust calls for those agents and refuses any other agent without
forwarding; without keys it forwards calls unchanged (and the manager refuses them unsigned).
roslibpy over a real WebSocket server, the manager on an in-process bus; then ``cobench node
gateway --agent-key`` as a process in front of a ``cobench node taskmanager --authenticate``.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import pytest
import roslibpy
from prochelpers import Proc, Procs, cobench, free_port, loopback
from websockets.sync.client import connect

from cobench.runtime import InProcessBus
from cobench.runtime.auth import AgentAuthenticator, agent_key
from cobench.runtime.rosbridge.gateway import RosbridgeGateway, RosbridgeServer
from cobench.runtime.tasktree import ADJUST, GET, TaskStore, TaskTreeManager
from cobench.tasks import load_task_definition

SECRET = "agents-secret-for-gateway-tests"
"""The agents' secret the manager derives keys from (not the transport token)."""

TRANSPORT_TOKEN = "transport-token-for-gateway-tests"
DEADLINE = 5.0
ADJUST_TYPE = "cobench/AdjustTaskTree"


@pytest.fixture
def bus() -> Iterator[InProcessBus]:
    bus = InProcessBus()
    try:
        yield bus
    finally:
        bus.close()


@pytest.fixture
def manager(bus: InProcessBus, tmp_path: Path) -> Iterator[TaskTreeManager]:
    store = TaskStore(tmp_path / "construction.taskdb")
    authenticator = AgentAuthenticator(SECRET)
    try:
        with TaskTreeManager(
            load_task_definition("construction"), store, bus, authenticator=authenticator
        ) as manager:
            yield manager
    finally:
        store.close()


def serve(bus: InProcessBus, stack: ExitStack, **options: Any) -> RosbridgeServer:
    gateway = stack.enter_context(RosbridgeGateway(bus, service_timeout=DEADLINE, **options))
    return stack.enter_context(RosbridgeServer(gateway, port=0, close_timeout=0.2))


def ros_client(server: RosbridgeServer, stack: ExitStack) -> roslibpy.Ros:
    client = roslibpy.Ros(host="127.0.0.1", port=server.port)
    client.run(timeout=DEADLINE)
    stack.callback(client.close)
    return client


@pytest.fixture
def stack() -> Iterator[ExitStack]:
    with ExitStack() as stack:
        yield stack


def adjust(ros: roslibpy.Ros, **request: Any) -> dict[str, Any]:
    service = roslibpy.Service(ros, ADJUST, ADJUST_TYPE)
    reply: dict[str, Any] = service.call(roslibpy.ServiceRequest(request), timeout=DEADLINE)
    return reply


def test_the_gateway_signs_for_its_users_agents(
    bus: InProcessBus, manager: TaskTreeManager, stack: ExitStack
) -> None:
    server = serve(bus, stack, keys={"human": agent_key(SECRET, "human")})
    ros = ros_client(server, stack)
    reply = adjust(ros, op="claim", node="place_top", agent="human")
    assert reply["ok"] is True, reply
    assert reply["version"] == 1
    assert manager.store.history() == [(1, "claim", "place_top", "human")]
    # A signature of the web user's own (here a bogus one) is replaced by the gateway's.
    bogus = {"issued": 1.0, "mac": "00" * 32, "request_id": "mine"}
    assert adjust(ros, op="start", node="place_top", agent="human", **bogus)["ok"] is True
    assert manager.version == 2


def test_the_gateway_refuses_other_agents_without_forwarding(
    bus: InProcessBus, manager: TaskTreeManager, stack: ExitStack
) -> None:
    keys = {"human": agent_key(SECRET, "human"), "visitor": agent_key(SECRET, "visitor")}
    server = serve(bus, stack, keys=keys)
    ros = ros_client(server, stack)
    with pytest.raises(roslibpy.core.ServiceException) as caught:
        adjust(ros, op="claim", node="join_bases", agent="robot")
    message = str(caught.value)
    assert "may not act as agent 'robot'" in message
    assert "'human', 'visitor'" in message
    assert manager.version == 0
    assert manager.store.history() == []


def test_a_refusal_is_a_failed_service_response_with_the_callers_id(
    bus: InProcessBus, manager: TaskTreeManager, stack: ExitStack
) -> None:
    server = serve(bus, stack, keys={"human": agent_key(SECRET, "human")})
    with connect(server.url, open_timeout=DEADLINE, close_timeout=1) as ws:
        call = {"op": "call_service", "service": ADJUST, "id": "call-7"}
        ws.send(json.dumps({**call, "args": {"op": "claim", "node": "build", "agent": "robot"}}))
        replies = [json.loads(ws.recv(timeout=DEADLINE)) for _ in range(2)]
    response = next(r for r in replies if r["op"] == "service_response")
    assert response["result"] is False
    assert response["id"] == "call-7"
    assert "'robot'" in response["values"]
    assert "'human'" in response["values"]
    assert manager.version == 0


def test_a_malformed_call_for_a_allowed_agent_is_refused_by_the_manager(
    bus: InProcessBus, manager: TaskTreeManager, stack: ExitStack
) -> None:
    server = serve(bus, stack, keys={"human": agent_key(SECRET, "human")})
    reply = adjust(ros_client(server, stack), op="bogus", node="build", agent="human")
    assert reply["ok"] is False
    assert reply["code"] == "invalid_request"
    assert manager.version == 0


def test_without_keys_calls_are_forwarded_as_they_are(
    bus: InProcessBus, manager: TaskTreeManager, stack: ExitStack
) -> None:
    ros = ros_client(serve(bus, stack), stack)
    reply = adjust(ros, op="claim", node="place_top", agent="human")
    assert reply["ok"] is False
    assert reply["code"] == "unauthenticated"
    assert "missing signature" in reply["reason"]
    assert manager.version == 0


def test_a_gateway_with_keys_derived_from_the_transport_token_is_refused(
    bus: InProcessBus, manager: TaskTreeManager, stack: ExitStack
) -> None:
    server = serve(bus, stack, keys={"human": agent_key(TRANSPORT_TOKEN, "human")})
    reply = adjust(ros_client(server, stack), op="claim", node="place_top", agent="human")
    assert reply["ok"] is False
    assert reply["code"] == "unauthenticated"
    assert "wrong agent key" in reply["reason"]
    assert manager.version == 0


def test_a_gateway_refuses_a_malformed_key(bus: InProcessBus) -> None:
    with pytest.raises(ValueError, match="agent key of agent 'human'"):
        RosbridgeGateway(bus, keys={"human": SECRET})


# -- cobench node gateway --agent-key, as a process -------------------------------------------


Spawn = Callable[..., Proc]
NO_SECRETS = ("COBENCH_TOKEN", "COBENCH_AGENT_KEY", "COBENCH_AUTH_SECRET", "COBENCH_GATEWAY_KEYS")


@pytest.fixture
def spawn(tmp_path: Path) -> Iterator[Spawn]:
    """Starts ``cobench ARGS`` (without the cobench secrets in its environment, plus ``env``);
    every process is killed and reaped at teardown."""
    procs = Procs(tmp_path)

    def start(*args: str, **env: str) -> Proc:
        environment = {n: v for n, v in os.environ.items() if n not in NO_SECRETS} | env
        return procs.spawn(cobench(*args), environment)

    try:
        yield start
    finally:
        procs.cleanup()


def call_service(ws: Any, service: str, args: dict[str, Any], rid: str) -> dict[str, Any]:
    """The ``service_response`` to one ``call_service`` (status messages skipped)."""
    ws.send(json.dumps({"op": "call_service", "service": service, "args": args, "id": rid}))
    while True:
        reply: dict[str, Any] = json.loads(ws.recv(timeout=DEADLINE))
        if reply.get("op") == "service_response" and reply.get("id") == rid:
            return reply


def gateway_sees_the_manager(ws: Any) -> None:
    end = time.monotonic() + 15.0
    while not call_service(ws, GET, {}, "get")["result"]:  # Zenoh has not found it yet
        if time.monotonic() > end:
            pytest.fail("the gateway did not reach the manager in 15 s")
        time.sleep(0.1)


@pytest.mark.slow
def test_the_gateway_node_signs_as_its_listed_agents_only(spawn: Spawn, tmp_path: Path) -> None:
    endpoint = loopback()
    db = tmp_path / "gateway.taskdb"
    manager = spawn(
        "node",
        "taskmanager",
        "--authenticate",
        "--listen",
        endpoint,
        "--db",
        str(db),
        COBENCH_AUTH_SECRET=SECRET,
    ).wait_ready("authenticating agents")
    port = free_port()
    human = f"human={agent_key(SECRET, 'human')}"
    gateway = spawn(
        "node", "gateway", "--port", str(port), "--connect", endpoint, "--agent-key", human
    ).wait_ready("gateway node ready:")
    assert "signing as 'human'" in gateway.text()
    with connect(f"ws://127.0.0.1:{port}/", open_timeout=DEADLINE, close_timeout=1) as ws:
        gateway_sees_the_manager(ws)
        claim = {"op": "claim", "node": "place_top", "agent": "human"}
        ok = call_service(ws, ADJUST, claim, "a1")
        assert ok["result"] is True, ok
        assert ok["values"]["ok"] is True, ok
        assert ok["values"]["version"] == 1
        robot = call_service(ws, ADJUST, {**claim, "node": "join_bases", "agent": "robot"}, "a2")
        assert robot["result"] is False
        assert "may not act as agent 'robot'" in robot["values"]
        assert call_service(ws, GET, {}, "g2")["values"]["snapshot"]["version"] == 1
    assert gateway.process.poll() is None  # still serving
    gateway.process.terminate()
    assert gateway.process.wait(timeout=15) == 0, gateway.errors()
    manager.process.terminate()
    assert manager.process.wait(timeout=15) == 0, manager.errors()


@pytest.mark.slow
def test_the_gateway_node_takes_its_keys_from_the_environment(spawn: Spawn) -> None:
    keys = f"human={agent_key(SECRET, 'human')},visitor={agent_key(SECRET, 'visitor')}"
    port = free_port()
    gateway = spawn(
        "node",
        "gateway",
        "--port",
        str(port),
        "--listen",
        loopback(),
        COBENCH_GATEWAY_KEYS=keys,
    ).wait_ready("gateway node ready:")
    assert "signing as 'human', 'visitor'" in gateway.text()
    with connect(f"ws://127.0.0.1:{port}/", open_timeout=DEADLINE, close_timeout=1) as ws:
        # No manager on this bus: the refusal comes from the gateway, without forwarding.
        robot = {"op": "claim", "node": "join_bases", "agent": "robot"}
        refused = call_service(ws, ADJUST, robot, "a1")
        assert refused["result"] is False
        assert "may not act as agent 'robot'" in refused["values"]
        assert "'human', 'visitor'" in refused["values"]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "env", "expected"),
    [
        (["--agent-key", "human"], {}, "--agent-key entry 1 is not AGENT=KEY"),
        (["--agent-key", "human=abc"], {}, "--agent-key entry 1 (agent 'human')"),
        (
            [],
            {"COBENCH_GATEWAY_KEYS": "human=abc"},
            "$COBENCH_GATEWAY_KEYS entry 1 (agent 'human')",
        ),
        (
            [],
            {"COBENCH_GATEWAY_KEYS": f"human={agent_key(SECRET, 'human')},robot"},
            "$COBENCH_GATEWAY_KEYS entry 2 is not AGENT=KEY",
        ),
    ],
)
def test_a_malformed_agent_key_entry_exits_2_naming_it(
    spawn: Spawn, args: list[str], env: dict[str, str], expected: str
) -> None:
    gateway = spawn(
        "node", "gateway", "--port", str(free_port()), "--listen", loopback(), *args, **env
    )
    assert gateway.process.wait(timeout=30) == 2
    assert expected in gateway.errors()
    assert "ready" not in gateway.text()
