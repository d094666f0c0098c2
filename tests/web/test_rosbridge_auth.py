"""The rosbridge gateway in front of a task tree manager that authenticates agents: with agent
keys it signs its web users' adjust calls for those agents and refuses any other agent without
forwarding; without keys it forwards calls unchanged (and the manager refuses them unsigned).
roslibpy over a real WebSocket server, the manager on an in-process bus.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import pytest
import roslibpy
from websockets.sync.client import connect

from cobench.runtime import InProcessBus
from cobench.runtime.auth import AgentAuthenticator, agent_key
from cobench.runtime.tasktree import ADJUST, TaskStore, TaskTreeManager
from cobench.tasks import load_task_definition
from cobench.web.rosbridge import RosbridgeGateway, RosbridgeServer

TOKEN = "deployment-token-for-gateway-tests"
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
    authenticator = AgentAuthenticator(TOKEN)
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
    server = serve(bus, stack, keys={"human": agent_key(TOKEN, "human")})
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
    keys = {"human": agent_key(TOKEN, "human"), "visitor": agent_key(TOKEN, "visitor")}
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
    server = serve(bus, stack, keys={"human": agent_key(TOKEN, "human")})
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
    server = serve(bus, stack, keys={"human": agent_key(TOKEN, "human")})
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


def test_a_gateway_refuses_a_malformed_key(bus: InProcessBus) -> None:
    with pytest.raises(ValueError, match="agent key of agent 'human'"):
        RosbridgeGateway(bus, keys={"human": TOKEN})
