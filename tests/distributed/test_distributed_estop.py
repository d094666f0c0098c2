"""The emergency stop of a distributed episode (every node its own process, on a real Zenoh
bus on loopback): ``/emergency_stop`` from another session stops the simulator's arms, the
executive node holds its executions too (it mirrors ``/emergency_stop/state``) and its
heartbeat goes out at 10 Hz; the stop holds while sim time goes on, until a person releases
it by name, and then the episode completes."""

from __future__ import annotations

import io
import threading
import time
from typing import Any

import pytest
from prochelpers import loopback, wait_for

from cobench.runtime.clock import CLOCK_TOPIC, decode_clock
from cobench.runtime.codec import decode
from cobench.runtime.executive.emergency import (
    HEARTBEAT_TOPIC,
    RELEASE_TOPIC,
    STATE_TOPIC,
    STOP_TOPIC,
    release_payload,
    stop_payload,
)
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions
from cobench.scenarios.config import ScenarioConfig
from cobench.scenarios.distributed import run_distributed

pytestmark = pytest.mark.slow

ENGAGE_AT = 3.0
HOLD = 2.0


def test_a_stop_on_the_bus_holds_a_distributed_episode_until_released(tmp_path: Any) -> None:
    endpoint = loopback()
    bus = ZenohBus(ZenohOptions(listen=(endpoint,)))
    clock = [0.0]
    beats: list[float] = []
    states: list[dict[str, Any]] = []
    bus.subscribe(CLOCK_TOPIC, lambda payload: clock.__setitem__(0, decode_clock(payload)))
    bus.subscribe(HEARTBEAT_TOPIC, lambda payload: beats.append(time.monotonic()))
    bus.subscribe(STATE_TOPIC, lambda payload: states.append(decode(payload)))
    out: dict[str, Any] = {}

    def run() -> None:
        try:
            out["result"] = run_distributed(
                ScenarioConfig("fig5", seed=0), log=io.StringIO(), endpoint=endpoint
            )
        except BaseException as error:
            out["error"] = error

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        wait_for(lambda: clock[0] >= ENGAGE_AT or not thread.is_alive(), 180.0, "t = 3 s")
        assert thread.is_alive(), out
        bus.publish(STOP_TOPIC, stop_payload())
        wait_for(lambda: bool(states) and states[-1]["engaged"], 10.0, "the sim's engaged state")
        assert states[-1]["owner"] == "sim"
        assert states[-1]["source"] == "topic"
        engaged_at = clock[0]
        wait_for(lambda: clock[0] >= engaged_at + HOLD, 60.0, "sim time to go on while stopped")
        assert states[-1]["engaged"]  # it holds by itself
        recent = [t for t in beats if t > time.monotonic() - 2.0]
        assert len(recent) >= 10  # the executive node's heartbeat, about 10 Hz
        bus.publish(RELEASE_TOPIC, release_payload("alice"))
        wait_for(lambda: not states[-1]["engaged"], 10.0, "the release")
        thread.join(timeout=240.0)
    finally:
        bus.close()
    assert "error" not in out, out.get("error")
    result = out["result"]
    assert result["completed"]
    events = result["events"]
    ours = [e for e in events if e["agent"] == "estop"]
    assert [e["type"] for e in ours] == ["stopped", "released"]
    assert ours[1]["by"] == "alice"
    stopped_at, released_at = ours[0]["t"], ours[1]["t"]
    assert released_at - stopped_at >= HOLD - 0.1
    robot = [e for e in events if e["agent"] == "robot"]
    kinds = [e["type"] for e in robot]
    assert "emergency_stop" in kinds
    assert "emergency_release" in kinds
    stop = next(e for e in robot if e["type"] == "emergency_stop")
    assert stopped_at <= stop["t"] <= stopped_at + 0.1  # the executive held within a tick or so
    during = [e for e in robot if stop["t"] < e["t"] < released_at]
    assert [e["type"] for e in during] in ([], ["emergency_release"])  # nothing done meanwhile
