"""The lockstep protocol on an in-process bus: the simulator's half (SimRun), the executive's
half (ExecutiveHost), the social force node with sim time and a task tree manager give the
embedded episode to the bit. The same parts as separate processes: test_distributed_run.py."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from cobench.runtime.bus import InProcessBus
from cobench.runtime.codec import decode
from cobench.runtime.distributed import TickReply, tick_service
from cobench.runtime.nodes.social_force import SocialForceNode
from cobench.runtime.tasktree.manager import TaskTreeManager
from cobench.runtime.tasktree.store import TaskStore
from cobench.scenarios.config import Policy, ScenarioConfig
from cobench.scenarios.distributed import SimRun, start_executive
from cobench.scenarios.episode import run_scenario
from cobench.scenarios.robot import TASK, social_force_params
from cobench.tasks import load_task_definition


@pytest.fixture
def parts(tmp_path: Path) -> Iterator[Any]:
    bus = InProcessBus()
    managers: list[tuple[TaskTreeManager, TaskStore]] = []
    opened: list[Any] = []

    def new_manager() -> None:
        """A manager with a fresh tree (its own new file) in place of the running one."""
        if managers:
            manager, store = managers[-1]
            manager.stop()
            store.close()
        store = TaskStore(tmp_path / f"tree-{len(managers)}.taskdb")
        managers.append((TaskTreeManager(load_task_definition(TASK), store, bus).start(), store))

    new_manager()

    def start(config: ScenarioConfig, journal: Path | None = None) -> SimRun:
        if config.policy is not Policy.RANDOM:
            opened.append(SocialForceNode(bus, "human", social_force_params(config), sim_time=True))
        opened.append(start_executive(bus, config))
        return SimRun(bus, config, startup=10.0, journal=journal)

    yield bus, start, new_manager
    for part in reversed(opened):
        part.close()
    manager, store = managers[-1]
    manager.stop()
    store.close()
    bus.close()


def _same(config: ScenarioConfig, start: Any) -> None:
    distributed = start(config).run().to_dict()
    embedded = run_scenario(config).to_dict()
    assert json.dumps(distributed) == json.dumps(embedded)


def test_a_lockstep_peer_episode_is_the_embedded_one(parts: Any) -> None:
    _, start, _ = parts
    _same(ScenarioConfig("fig5", seed=0), start)


def test_a_lockstep_random_baseline_needs_no_social_force(parts: Any) -> None:
    _, start, _ = parts
    _same(ScenarioConfig("fig5", seed=2, policy=Policy.RANDOM), start)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["fig4", "fig6"])
def test_lockstep_student_and_instructor_episodes_are_the_embedded_ones(
    parts: Any, scenario: str
) -> None:
    _, start, _ = parts
    _same(ScenarioConfig(scenario, seed=1), start)


def _die_at(run: SimRun, bus: InProcessBus, t: float) -> None:
    """Play ``run`` until sim time ``t``, then stop it: it leaves only its journal."""
    from cobench.runtime.clock import CLOCK_TOPIC, decode_clock

    def stop_at(payload: bytes) -> None:
        if decode_clock(payload) >= t:
            run.stop()

    subscription = bus.subscribe(CLOCK_TOPIC, stop_at)
    run.run()
    subscription.close()


def test_a_simulator_started_again_on_its_journal_goes_on_with_the_same_episode(
    parts: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from cobench.runtime.clock import CLOCK_TOPIC, decode_clock

    bus, start, _ = parts
    config = ScenarioConfig("fig5", seed=0)
    journal = tmp_path / "sim.journal"
    _die_at(start(config, journal), bus, 5.0)
    ticks: list[float] = []
    bus.subscribe(CLOCK_TOPIC, lambda payload: ticks.append(decode_clock(payload)))
    resumed = SimRun(bus, config, startup=10.0, journal=journal).run().to_dict()
    assert json.dumps(resumed) == json.dumps(run_scenario(config).to_dict())
    # The second simulator replayed the first one's ticks without sending them again.
    assert ticks[0] == pytest.approx(5.01)
    assert "replayed the episode to t=5.01 s; live again" in capsys.readouterr().out


def test_a_journal_is_not_replayed_against_a_fresh_manager(parts: Any, tmp_path: Path) -> None:
    bus, start, new_manager = parts
    config = ScenarioConfig("fig5", seed=0, policy=Policy.RANDOM, max_time=8.0)
    journal = tmp_path / "sim.journal"
    _die_at(start(config, journal), bus, 5.0)
    new_manager()  # a new --db: the tree the journal saw is gone
    with pytest.raises(RuntimeError, match=r"tree is at version 0, but .* saw it at version [1-9]"):
        SimRun(bus, config, startup=5.0, journal=journal).run()


def test_the_journal_of_an_episode_that_ended_is_not_replayed(parts: Any, tmp_path: Path) -> None:
    from cobench.runtime.distributed import JournalDivergenceError, JournalError

    bus, start, _ = parts
    config = ScenarioConfig("fig5", seed=0, policy=Policy.RANDOM, max_time=2.0)
    journal = tmp_path / "sim.journal"
    kept: list[Any] = []
    result = start(config, journal).run(kept.append)
    assert kept == [result]  # kept before the journal was marked ended
    before = journal.read_bytes()
    with pytest.raises(JournalError, match="an episode that has ended"):
        SimRun(bus, config, startup=5.0, journal=journal).run()
    assert journal.read_bytes() == before
    # Unmarked, and with an answer the episode never asks for: the replay says it diverged.
    lines = before.splitlines(keepends=True)
    assert lines[-1] == b'{"ended":true}\n'
    calls = [line for line in lines if line.startswith(b'{"service"')]
    journal.write_bytes(b"".join([*lines[:-1], calls[-1]]))
    with pytest.raises(JournalDivergenceError, match=r"answers of .* left over"):
        SimRun(bus, config, startup=5.0, journal=journal).run()


def test_an_executive_for_another_episode_is_refused_before_anything_moves(parts: Any) -> None:
    bus, start, _ = parts
    start(ScenarioConfig("fig5", seed=0))  # the executive runs seed 0
    other = SimRun(bus, ScenarioConfig("fig5", seed=1), startup=5.0)
    with pytest.raises(RuntimeError, match="same scenario arguments"):
        other.wait_for_nodes()


def test_a_malformed_tick_is_answered_with_an_error_and_changes_nothing(parts: Any) -> None:
    bus, start, _ = parts
    start(ScenarioConfig("fig5", seed=0, policy=Policy.RANDOM))
    reply = decode(bus.call(tick_service("robot"), b'{"seq": "one"}', 5.0), TickReply)
    assert not reply.ok
    assert "invalid tick request" in reply.error
    assert reply.events == []


def test_a_lockstep_episode_recorded_from_the_bus_replays_every_decision(
    parts: Any, tmp_path: Path
) -> None:
    from cobench.runtime.clock import CLOCK_TOPIC
    from cobench.runtime.recording import McapRecorder, replay
    from cobench.runtime.recording.topics import EPISODE_TOPICS

    bus, start, _ = parts
    path = tmp_path / "distributed.mcap"
    recorder = McapRecorder(path, bus, [*EPISODE_TOPICS, CLOCK_TOPIC])
    try:
        result = start(ScenarioConfig("fig5", seed=0)).run()
    finally:
        recorder.close()
    report = replay(path)
    assert report.ok, report.to_dict(limit=3)
    decisions = sum(1 for e in result.events if e["agent"] == "robot")
    assert report.decisions > decisions > 0  # a decision every 50 ms; events only on change


def test_the_node_kinds_offer_every_scenario_and_policy() -> None:
    import argparse

    from cobench.apps.cli.node import configure
    from cobench.scenarios.config import SCENARIOS, Policy

    parser = argparse.ArgumentParser(prog="cobench node")
    configure(parser)
    for kind in ("sim", "executive"):
        for name in SCENARIOS:
            for policy in Policy:
                args = parser.parse_args([kind, name, "--policy", policy.value])
                assert (args.scenario, args.policy) == (name, policy.value)


def _at(bus: InProcessBus, t: float, then: Any) -> Any:
    """Call ``then()`` once, from the simulator's thread, at the first tick at or after ``t``."""
    from cobench.runtime.clock import CLOCK_TOPIC, decode_clock

    done: list[bool] = []

    def watch(payload: bytes) -> None:
        if not done and decode_clock(payload) >= t:
            done.append(True)
            then()

    return bus.subscribe(CLOCK_TOPIC, watch)


def _cut_to_the_middle_of_the_last_tick(journal: Path) -> None:
    """Leave the journal as a kill in the middle of its last tick would: the tick's request
    and its first answer (if any), nothing after."""
    lines = journal.read_bytes().splitlines(keepends=True)
    last = max(k for k, line in enumerate(lines) if line.startswith(b'{"received"'))
    after = [k for k in range(last + 1, len(lines)) if lines[k].startswith(b'{"service"')]
    journal.write_bytes(b"".join(lines[: (after[0] + 1) if after else last + 1]))


@pytest.mark.parametrize("when", [2.0, 6.5])
@pytest.mark.parametrize("mid_tick", [False, True])
def test_an_executive_started_again_on_its_journal_leaves_the_episode_as_it_was(
    parts: Any, tmp_path: Path, when: float, mid_tick: bool
) -> None:
    bus, _, _ = parts
    config = ScenarioConfig("fig5", seed=0)
    force = SocialForceNode(bus, "human", social_force_params(config), sim_time=True)
    journal = tmp_path / "executive.journal"
    hosts = [start_executive(bus, config, journal)]

    def kill_and_restart() -> None:
        hosts[-1].close()  # the dead one says nothing more; its journal stays
        if mid_tick:
            _cut_to_the_middle_of_the_last_tick(journal)
        hosts.append(start_executive(bus, config, journal))

    watch = _at(bus, when, kill_and_restart)
    try:
        resumed = SimRun(bus, config, startup=10.0).run().to_dict()
    finally:
        watch.close()
        hosts[-1].close()
        force.close()
    assert len(hosts) == 2
    assert hosts[1].resumed > 0
    assert hosts[1].first is not None
    assert json.dumps(resumed) == json.dumps(run_scenario(config).to_dict())


def test_an_executive_does_not_resume_against_a_fresh_manager(parts: Any, tmp_path: Path) -> None:
    bus, _, new_manager = parts
    config = ScenarioConfig("fig5", seed=0, policy=Policy.RANDOM, max_time=8.0)
    journal = tmp_path / "executive.journal"
    host = start_executive(bus, config, journal)
    run = SimRun(bus, config, startup=10.0)
    watch = _at(bus, 4.0, run.stop)
    run.run()
    watch.close()
    host.close()
    new_manager()
    with pytest.raises(RuntimeError, match=r"tree is at version 0, but .* saw it at version [1-9]"):
        start_executive(bus, config, journal)


@pytest.mark.parametrize("when", [2.0, 6.5])
def test_a_social_force_node_started_again_leaves_the_episode_as_it_was(
    parts: Any, when: float
) -> None:
    """The node is gone for a second of wall time while the world goes on to the next
    decision and stops there; the new one takes the hand's history from the simulator."""
    import threading

    bus, _, _ = parts
    config = ScenarioConfig("fig5", seed=0)
    params = social_force_params(config)
    nodes = [SocialForceNode(bus, "human", params, sim_time=True)]
    host = start_executive(bus, config)

    def restart() -> None:
        nodes.append(SocialForceNode(bus, "human", params, sim_time=True))

    def kill() -> None:
        nodes[-1].close()
        threading.Timer(1.0, restart).start()

    watch = _at(bus, when, kill)
    try:
        resumed = SimRun(bus, config, startup=10.0).run().to_dict()
    finally:
        watch.close()
        host.close()
        for node in nodes:
            node.close()
    assert len(nodes) == 2
    assert nodes[1].restored > 0
    assert json.dumps(resumed) == json.dumps(run_scenario(config).to_dict())


def test_a_tick_with_one_bad_arm_is_refused_and_no_arm_changes(parts: Any) -> None:
    import numpy as np

    from cobench.robot.command_state import CommandState
    from cobench.runtime.codec import encode
    from cobench.runtime.distributed import ArmState, TickRequest

    bus, _, _ = parts
    host = start_executive(bus, ScenarioConfig("fig5", seed=0, policy=Policy.RANDOM))
    try:
        holding = CommandState.holding(0.0, np.zeros(5), 0.01).to_dict()
        good = ArmState([0.0] * 5, 0.01, False, [0.1, 0.2, 0.3], holding, 0.0)
        bad = ArmState([0.0] * 4, 0.01, False, [0.1, 0.2, 0.3], holding, 0.0)
        names = sorted(host.arms)
        request = TickRequest(
            1, 0.0, None, 0.0, None, {}, dict(zip(names, [good, bad], strict=True)), {}
        )
        reply = decode(bus.call(tick_service("robot"), encode(request), 5.0), TickReply)
        assert not reply.ok
        assert "expected 5 finite joint angles" in reply.error
        assert host.ticks == 0
        assert not any(arm.synced for arm in host.arms.values())
    finally:
        host.close()


class _Flaky:
    """An executive whose second tick raises once (and then ticks on), as a real one may
    when the manager is out of reach past its patience."""

    def __init__(self) -> None:
        self.calls = 0
        self.executing: str | None = None
        self.done_order: list[str] = []
        self.on_decision: Any = None

    def tick(self, senses: Any) -> list[dict[str, Any]]:
        self.calls += 1
        if self.calls == 2:
            raise RuntimeError("the manager is out of reach")
        return [{"type": "tick", "t": senses.t, "call": self.calls}]

    def job(self, arm: str) -> None:
        return None


def test_a_tick_that_raised_is_made_again_raising_and_the_new_executive_goes_on(
    tmp_path: Path,
) -> None:
    import numpy as np

    from cobench.robot.command_state import CommandState
    from cobench.runtime.codec import encode
    from cobench.runtime.distributed import ArmState, ExecutiveHost, JournalBus, TickRequest
    from cobench.tasks import TaskTree

    bus = InProcessBus()
    tree = TaskTree(load_task_definition(TASK))
    holding = CommandState.holding(0.0, np.zeros(5), 0.01).to_dict()
    arm = ArmState([0.0] * 5, 0.01, False, [0.1, 0.2, 0.3], holding, 0.0)

    def tick(seq: int) -> TickReply:
        request = TickRequest(seq, seq * 0.01, None, 0.0, None, {}, {"arm": arm}, {})
        return decode(bus.call(tick_service("robot"), encode(request), 5.0), TickReply)

    path = tmp_path / "executive.journal"
    hosts = []
    for _ in range(2):
        journal = JournalBus(bus, path, {"node": "executive"})
        host = ExecutiveHost(
            bus, "robot", ["arm"], lambda arms, world: _Flaky(), tree, journal=journal
        )
        hosts.append((host.start(), journal))
        if len(hosts) == 1:
            answers = [tick(1), tick(2), tick(2), tick(3)]  # the simulator asks 2 again
            assert [a.ok for a in answers] == [True, False, True, True]
            assert "the executive raised: the manager is out of reach" in answers[1].error
            host.close()
            journal.close()
    resumed, journal = hosts[1]
    try:
        assert resumed.resumed == 4  # the raising one too, as it came
        assert tick(3).events == answers[3].events  # the last tick's answer, as given
        assert tick(4).events == [{"type": "tick", "t": 0.04, "call": 5}]  # as the dead one's would
    finally:
        resumed.close()
        journal.close()
        bus.close()
