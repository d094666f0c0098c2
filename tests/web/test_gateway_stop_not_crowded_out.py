"""A client's emergency stop is never dropped by the gateway's per-client publish limit: a
client whose hand commands are still waiting for the bus (the limit reached, so more of them
are dropped) still gets its stop onto the bus."""

from __future__ import annotations

import json
import threading

from cobench.runtime.bus import InProcessBus
from cobench.runtime.rosbridge.gateway import RosbridgeGateway


def _hand(k: int) -> str:
    point = {"x": 0.1 * k, "y": 0.0, "z": 0.1}
    msg = {"header": {"stamp": {"sec": k, "nanosec": 0}, "frame_id": "world"}, "point": point}
    return json.dumps({"op": "publish", "topic": "/hand/command", "msg": msg})


def test_a_stop_gets_through_when_the_hand_commands_fill_the_limit() -> None:
    bus = InProcessBus()
    gate = threading.Event()
    stops: list[bytes] = []
    hands: list[bytes] = []

    def slow(payload: bytes) -> None:  # the bus is slow to take the hand
        gate.wait(10)
        hands.append(payload)

    bus.subscribe("/hand/command", slow)
    bus.subscribe("/emergency_stop", stops.append)
    gateway = RosbridgeGateway(bus, max_pending_publishes=2)
    session = gateway.connect(lambda: None)
    try:
        for k in range(5):  # two wait for the bus, the other three are dropped
            gateway.receive(session, _hand(k))
        stop = {"op": "publish", "topic": "/emergency_stop", "msg": {"data": True}}
        gateway.receive(session, json.dumps(stop))
        assert not any(b"emergency_stop" in m for m in session.pull())  # not refused
        gate.set()  # the bus catches up: the stop, queued behind the hands, arrives
        pause = threading.Event()
        for _ in range(200):
            if stops:
                break
            pause.wait(0.05)
        assert stops == [b'{"data":true}']
        assert len(hands) == 2  # the limit held for the hand
    finally:
        gate.set()
        gateway.close()
        bus.close()
