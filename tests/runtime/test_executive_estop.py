"""The cooperative executive under the emergency stop (``Senses.emergency_stop``), on fake arms
in explicit time: within the tick it engages every arm is stopped and the executive reports
it; while it holds no arm is commanded and nothing is decided or claimed; once released the
executions go on from where they stopped and the skill completes."""

from __future__ import annotations

import numpy as np
from test_executive import AGENT, DT, Rig, joint_commands, started_on, stops

from cobench.runtime.executive import ArmReading, Work


def test_an_emergency_stop_halts_every_arm_within_a_tick_and_holds_until_released() -> None:
    rig = Rig("peer")
    busy = rig.force_on("pickup_red")
    started_on(rig, "locate_blue", busy)
    right, left = rig.controllers["right_arm"], rig.controllers["left_arm"]
    before = right.joint_positions()
    decisions = rig.executive.decisions
    events = rig.step(busy, emergency_stop=True)
    assert [(e["type"], e["node"]) for e in events] == [("emergency_stop", "locate_blue")]
    assert events[0]["agent"] == AGENT
    engaged_at = rig.t
    assert stops(right, engaged_at)  # the arm running the skill took the stop in that tick
    assert rig.executive.job("right_arm") == (Work.TASK, "locate_blue")  # paused, not aborted
    held = right.joint_positions()
    assert np.max(np.abs(held - before)) < 0.05
    # Held for 3 s: a crowded table and a hand far away change nothing, nothing is decided.
    later = rig.run(3.0, busy, emergency_stop=True, arms={"right_arm": ArmReading(1.0, 0.0)})
    assert later == []
    assert rig.executive.decisions == decisions
    assert not joint_commands(right, engaged_at)
    assert not joint_commands(left, engaged_at)
    np.testing.assert_array_equal(right.joint_positions(), held)
    # Released: reported, the skill goes on from where it stopped and is done.
    released = rig.step(busy)
    assert ("emergency_release", "locate_blue") in [(e["type"], e["node"]) for e in released]
    assert joint_commands(right, rig.t - DT)
    rig.run(0.1, busy)
    assert np.max(np.abs(right.joint_positions() - held)) > 0
    assert rig.executive.decisions > decisions
    rig.run_until("skill_done", "locate_blue", busy)
    assert rig.status("locate_blue") == "done"
    assert [e["type"] for e in rig.events].count("emergency_stop") == 1


def test_an_idle_robot_under_the_stop_claims_nothing_until_released() -> None:
    rig = Rig("peer")
    busy = rig.force_on("pickup_red")
    rig.run(2.0, busy, emergency_stop=True)
    assert [e["type"] for e in rig.events] == ["emergency_stop"]
    assert rig.events[0]["node"] is None
    assert all(rig.owner(role) is None for role in ("join_bases", "place_top"))
    assert rig.executive.decisions == 0
    assert all(not c.commands for c in rig.controllers.values())
    rig.run(0.2, busy)
    assert rig.events[1]["type"] == "emergency_release"
    claims = [e["node"] for e in rig.events if e["type"] == "claim"]
    assert claims
    assert rig.owner(claims[0]) == AGENT
