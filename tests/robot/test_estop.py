"""The emergency stop's latch, ``stop_all`` and ``ArmHold``, in explicit time: any sequence of
engagements, releases, heartbeats and checks keeps the latch's promises (released only by a
person's release; a lost heartbeat engages it; bad input is refused and changes nothing), a
broken arm does not keep the others moving, and held arms stay held whatever they are told."""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cobench.robot import FakeArmController, StopCommand
from cobench.robot.estop import (
    ArmHold,
    EStopLatch,
    EStopParams,
    EStopState,
    EStopTransition,
    stop_all,
)
from cobench.runtime.distributed.arms import ArmState, RemoteArm
from cobench.scene import layout

TIMEOUT = 0.5
PEOPLE = ["alice", "Bob Smith", "operator-7"]
NOT_PEOPLE: list[Any] = ["", "   ", "a\nb", "x" * 65, None, 7, b"alice"]
SOURCES = ["button", "key", "topic", "signal"]

times = st.floats(min_value=0.0, max_value=100.0, allow_nan=False)
bad_times = st.sampled_from([math.nan, math.inf, -math.inf])
operations = st.one_of(
    st.tuples(st.just("engage"), times, st.sampled_from(SOURCES)),
    st.tuples(st.just("engage"), bad_times, st.sampled_from(SOURCES)),
    st.tuples(st.just("engage"), times, st.sampled_from(["", "a\tb", None])),
    st.tuples(st.just("release"), times, st.sampled_from(PEOPLE)),
    st.tuples(st.just("release"), times, st.sampled_from(NOT_PEOPLE)),
    st.tuples(st.just("release"), bad_times, st.sampled_from(PEOPLE)),
    st.tuples(st.just("heartbeat"), times, st.none()),
    st.tuples(st.just("heartbeat"), bad_times, st.none()),
    st.tuples(st.just("check"), times, st.none()),
    st.tuples(st.just("unwatch"), times, st.none()),
)


def apply(latch: EStopLatch, op: str, t: float, arg: Any) -> EStopTransition:
    call = getattr(latch, op)
    return call(t) if op in ("heartbeat", "check") else call(t, arg)  # type: ignore[no-any-return]


def valid_person(value: Any) -> bool:
    return isinstance(value, str) and 0 < len(value.strip()) <= 64 and value.strip().isprintable()


# generating 40 operations is slow on a loaded machine: no health check fails for it
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(operations, max_size=40))
def test_any_sequence_keeps_the_latchs_promises(ops: list[tuple[str, float, Any]]) -> None:
    latch = EStopLatch(EStopParams(heartbeat_timeout=TIMEOUT))
    told: list[EStopTransition] = []
    latch.subscribe(told.append)
    engaged, beat, engagements = False, None, 0  # the model
    for op, t, arg in ops:
        before = latch.snapshot()
        heard = len(told)
        if op == "unwatch":
            latch.unwatch()
            beat = None
            continue
        bad = not math.isfinite(t)
        if op == "engage":
            bad = bad or not (isinstance(arg, str) and arg.strip() and arg.strip().isprintable())
        if op == "release":
            bad = bad or not valid_person(arg)
        if bad:
            with pytest.raises(ValueError, match=f"^{op}: "):  # the message names the call
                apply(latch, op, t, arg)
            assert latch.snapshot() == before, f"a refused {op} changed the latch"
            assert len(told) == heard
            continue
        transition = apply(latch, op, t, arg)
        if op == "engage":
            changed = not engaged
            engaged = True
        elif op == "release":
            changed = engaged
            engaged = False
        elif op == "heartbeat":
            changed = False
            beat = t if beat is None else max(beat, t)
        else:  # check
            changed = beat is not None and t - beat > TIMEOUT and not engaged
            engaged = engaged or changed
            if changed:
                assert transition.source == "heartbeat"
        engagements += changed and engaged
        assert transition.changed is changed, (op, t, arg, before)
        assert transition.op == op
        assert transition.t == float(t)
        assert latch.engaged is engaged
        assert transition.engaged is engaged
        assert latch.engagements == engagements
        assert latch.watching is (beat is not None)
        if changed:
            assert told[-1] == transition
            assert len(told) == heard + 1
        else:
            assert len(told) == heard
        if before["engaged"] and not latch.engaged:  # released only by a person's release
            assert op == "release"
            assert transition.by == arg.strip()
            assert latch.snapshot()["released_by"] == arg.strip()


def test_a_stop_holds_until_a_person_releases_it() -> None:
    latch = EStopLatch()
    engaged = latch.engage(1.0, "button")
    assert engaged.changed
    assert (engaged.state, engaged.source, engaged.t) == (EStopState.ENGAGED, "button", 1.0)
    again = latch.engage(1.5, "topic")
    assert not again.changed
    assert again.source == "button"  # the first engagement stands
    for nobody in NOT_PEOPLE:
        with pytest.raises(ValueError, match="person"):
            latch.release(2.0, nobody)
        assert latch.engaged
    released = latch.release(3.0, " alice ")
    assert released.changed
    assert (released.state, released.by, released.source) == (EStopState.RELEASED, "alice", None)
    assert "engaged by the button" in released.reason
    assert not latch.release(4.0, "bob").changed  # released already: nothing to do
    assert latch.snapshot()["released_by"] == "alice"


def test_a_lost_heartbeat_engages_the_stop_and_a_release_does_not_hide_it() -> None:
    latch = EStopLatch(EStopParams(heartbeat_timeout=0.5))
    assert not latch.check(100.0).changed  # no heartbeat seen: nothing watched
    latch.heartbeat(0.0)
    latch.heartbeat(0.3)
    assert not latch.check(0.8).engaged  # 0.5 s old: still in time
    lost = latch.check(0.81)
    assert lost.changed
    assert lost.source == "heartbeat"
    assert "0.510 s old" in lost.reason
    latch.release(1.0, "alice")
    assert latch.check(1.0).engaged  # still no heartbeat: it engages again
    latch.release(1.1, "alice")
    latch.heartbeat(1.2)
    assert not latch.check(1.6).engaged
    latch.unwatch()  # the executive ended on purpose
    assert not latch.check(10.0).engaged


@pytest.mark.parametrize("timeout", [0.0, -1.0, math.nan, math.inf, True, "0.5"])
def test_bad_params_are_refused(timeout: Any) -> None:
    with pytest.raises(ValueError, match="heartbeat_timeout"):
        EStopParams(heartbeat_timeout=timeout)


def test_engagements_counted_once_each_when_threads_race() -> None:
    latch = EStopLatch()
    told: list[EStopTransition] = []
    lock = threading.Lock()

    def listen(transition: EStopTransition) -> None:
        with lock:
            told.append(transition)

    latch.subscribe(listen)

    def press(k: int) -> None:
        for n in range(300):
            latch.engage(float(n), "button")
            latch.release(float(n), f"person{k}")

    threads = [threading.Thread(target=press, args=(k,)) for k in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    engages = [t for t in told if t.op == "engage"]
    releases = [t for t in told if t.op == "release"]
    assert len(engages) == latch.engagements
    assert len(releases) == len(engages) - int(latch.engaged)


class Broken(FakeArmController):
    def stop(self) -> None:
        raise RuntimeError("the driver is gone")


def test_stop_all_stops_every_arm_past_one_that_raises() -> None:
    arms = {"a": FakeArmController(), "b": Broken(), "c": FakeArmController()}
    report = stop_all(arms)
    assert report.stopped == ("a", "c")
    assert report.failed == {"b": "RuntimeError: the driver is gone"}
    assert not report.ok
    for name in ("a", "c"):
        assert isinstance(arms[name].commands[-1], StopCommand)  # type: ignore[attr-defined]
    assert stop_all({"a": FakeArmController()}).ok


def remote_arm(name: str, q: np.ndarray, now: float = 0.0) -> RemoteArm:
    """A remote arm, holding ``q`` at ``now``: an arm with a command state."""
    arm = RemoteArm(name)
    arm.sync(
        ArmState(
            q=q.tolist(),
            gripper=0.01,
            settling=False,
            tcp=[0.0, 0.0, 0.0],
            command={
                "t0": now,
                "start": q.tolist(),
                "target": q.tolist(),
                "duration": 0.0,
                "gripper_target": 0.01,
                "finger_setpoint": 0.01,
            },
            now=now,
        )
    )
    return arm


def test_held_arms_keep_their_hold_whatever_they_are_commanded() -> None:
    rest = np.asarray(layout.REST_POSE, dtype=np.float64)
    arms = {name: remote_arm(name, rest) for name in layout.ARM_NAMES}
    elsewhere = rest + np.array([0.3, 0.4, -0.3, 0.4, 0.2])
    arms["left_arm"].command_joints(elsewhere, 2.0)  # moving when the stop comes
    latch = EStopLatch()
    hold = ArmHold(latch, arms)
    assert hold.apply() == ()
    latch.engage(0.0, "button")
    (stopped,) = hold.apply()
    assert stopped.kind == "stopped"
    assert stopped.source == "button"
    assert stopped.report is not None
    assert stopped.report.stopped == layout.ARM_NAMES
    assert hold.holding
    held = {name: arm.command.to_dict() for name, arm in arms.items()}
    assert all(not arm.is_commanded() for arm in arms.values())
    for arm in arms.values():  # an executive elsewhere still sends commands
        arm.command_joints(elsewhere, 1.0)
        arm.command_gripper(0.0)
    assert hold.apply() == ()
    assert {name: arm.command.to_dict() for name, arm in arms.items()} == held
    with pytest.raises(ValueError, match="person"):
        latch.release(1.0, "")
    hold.apply()
    assert hold.holding
    latch.release(1.0, "alice")
    (released,) = hold.apply()
    assert (released.kind, released.by) == ("released", "alice")
    arms["right_arm"].command_joints(elsewhere, 1.0)  # the owner's to command again
    hold.apply()
    assert arms["right_arm"].is_commanded()


def test_a_stop_engaged_and_released_between_two_looks_still_stops_the_arms() -> None:
    arms = {"a": FakeArmController()}
    latch = EStopLatch()
    hold = ArmHold(latch, arms)
    latch.engage(0.0, "signal")
    latch.release(0.001, "alice")
    changes = hold.apply()
    assert [change.kind for change in changes] == ["stopped", "released"]
    assert isinstance(arms["a"].commands[-1], StopCommand)
    assert not hold.holding
