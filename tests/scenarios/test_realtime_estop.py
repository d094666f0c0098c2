"""The real-time episode (what ``cobench demo`` plays) owns its arms' emergency stop: the
executive's heartbeat goes out at 10 Hz while it plays, a loop that stalls past the timeout
engages the stop (the arms held until a person releases it), ``/emergency_stop`` engages
it, and a release by name lets the robot go on."""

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


def test_a_stalled_loop_engages_the_stop_and_the_arms_wait_for_a_person(tmp_path: Path) -> None:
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
        rate = (len(beats) - 2) / (beats[-1] - beats[1])
        assert 7.0 <= rate <= 11.0, rate
        assert realtime.estop.watching
        assert not realtime.estop.engaged
        after_step = episode.hooks.after_step

        def stall(ep: Any, t: float) -> None:  # the loop hangs once, for 0.9 s
            episode.hooks.after_step = after_step
            time.sleep(0.9)
            after_step(ep, t)

        episode.hooks.after_step = stall  # type: ignore[method-assign]
        wait_for(lambda: realtime.estop.engaged, 10.0, "the lost heartbeat to engage the stop")
        assert realtime.estop.snapshot()["source"] == "heartbeat"
        wait_for(
            lambda: any(e["agent"] == "estop" and e["type"] == "stopped" for e in episode.events),
            10.0,
            "the arms to be stopped",
        )
        time.sleep(1.0)  # beating again, yet the arms stay held: only a person releases them
        assert realtime.estop.engaged
        assert not any(arm.is_commanded() for arm in arms)
        assert states[-1]["engaged"] is True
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
