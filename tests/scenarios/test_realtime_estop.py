"""The real-time episode (what ``cobench demo`` plays) owns its arms' emergency stop: the
executive's heartbeat goes out while it plays but the demo does not watch its own (a stalled
loop stalls its arms too, and must not stop the demo by itself), ``/emergency_stop`` engages
the stop, the arms are held until a person releases it by name, and the robot goes on."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest
from prochelpers import wait_for

from cobench.runtime.bus import InProcessBus
from cobench.runtime.codec import decode
from cobench.runtime.executive.emergency import (
    HEARTBEAT_TOPIC,
    RELEASE_TOPIC,
    STATE_TOPIC,
    STOP_TOPIC,
    release_payload,
)
from cobench.scenarios.realtime import RealTimeEpisode, RealTimeOptions
from cobench.scene import layout

pytestmark = pytest.mark.slow


def test_the_demo_beats_owns_its_stop_and_the_arms_wait_for_a_person(tmp_path: Path) -> None:
    bus = InProcessBus()
    beats: list[float] = []
    states: list[dict[str, Any]] = []
    bus.subscribe(HEARTBEAT_TOPIC, lambda payload: beats.append(time.monotonic()))
    bus.subscribe(STATE_TOPIC, lambda payload: states.append(decode(payload)))
    realtime = RealTimeEpisode(
        RealTimeOptions(mode="peer", kinect=False), bus, tmp_path / "tree.taskdb"
    )
    episode = realtime.episode
    arms = [episode.bench.arm(name) for name in layout.ARM_NAMES]
    realtime.start()
    try:
        wait_for(lambda: len(beats) >= 12, 30.0, "the executive's heartbeats")
        # its own heartbeat is not watched: one loop steps the executive and the arms
        assert not realtime.estop.watching
        after_step = episode.hooks.after_step

        def stall(ep: Any, t: float) -> None:  # the loop hangs once, for 0.9 s
            episode.hooks.after_step = after_step
            time.sleep(0.9)
            after_step(ep, t)

        stalls = len(beats)
        episode.hooks.after_step = stall  # type: ignore[method-assign]
        wait_for(lambda: len(beats) >= stalls + 12, 30.0, "the loop to go on after the stall")
        assert not realtime.estop.engaged  # a stall does not stop the demo by itself
        bus.publish(STOP_TOPIC, b'{"data": true}')
        wait_for(lambda: realtime.estop.engaged, 10.0, "the topic to engage the stop")
        assert realtime.estop.snapshot()["source"] == "topic"
        wait_for(
            lambda: any(e["agent"] == "estop" and e["type"] == "stopped" for e in episode.events),
            10.0,
            "the arms to be stopped",
        )
        time.sleep(1.0)  # the arms stay held: only a person releases them
        assert realtime.estop.engaged
        assert not any(arm.is_commanded() for arm in arms)
        wait_for(lambda: states[-1]["engaged"] is True, 10.0, "the state to say so")
        bus.publish(RELEASE_TOPIC, b'{"by": ""}')
        assert realtime.estop.engaged
        bus.publish(RELEASE_TOPIC, release_payload("alice"))
        assert not realtime.estop.engaged
        wait_for(
            lambda: any(e["type"] == "emergency_release" for e in episode.events),
            10.0,
            "the robot to be told",
        )
        bus.publish(STOP_TOPIC, b'{"data": true}')  # and the topic engages it again
        assert realtime.estop.snapshot()["source"] == "topic"
        wait_for(
            lambda: (
                [e["type"] for e in episode.events if e["agent"] == "estop"].count("stopped") == 2
            ),
            10.0,
            "the second stop",
        )
    finally:
        realtime.stop()
        bus.close()
    assert realtime.error is None
