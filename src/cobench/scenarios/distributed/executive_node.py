"""The executive node (``cobench node executive``): the scenario robot's executive served on the
bus, stepped by the simulator node, and the publisher of its decisions.

It publishes the executive's heartbeat (``/executive/heartbeat``, 10 Hz, while the process
lives) for whoever owns arms and watches it. The simulator owns the arms' emergency stop; each
tick request says whether it holds (``TickRequest.emergency_stop``), and the tick is made
with ``Senses.emergency_stop`` then, so the executive holds its executions and decides nothing
at that very tick (the simulator holds the arms whatever the executive sends)."""

from __future__ import annotations

import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cobench.planning import Decision, Observation
from cobench.runtime.bus import Bus
from cobench.runtime.codec import MessageError
from cobench.runtime.distributed import (
    ExecutiveHost,
    ForceFeed,
    JournalBus,
    PatientTaskTree,
    RemoteArm,
    check_same_manager,
    manager_version,
)
from cobench.runtime.executive.emergency import HeartbeatThread
from cobench.runtime.identity import ServerVerifier
from cobench.runtime.nodes.hand_history import fetch_hand_history
from cobench.runtime.nodes.messages import (
    HAND_TOPIC,
    decode_hand_position,
)
from cobench.runtime.recording.observation import HandWindows, publish_decision
from cobench.runtime.recording.publisher import force_record
from cobench.runtime.tasktree.client import TaskTreeClient
from cobench.scenarios.config import Policy, ScenarioConfig
from cobench.scenarios.distributed.arguments import (
    HUMAN,
    STARTUP,
    config_of,
    summary,
)
from cobench.scenarios.distributed.world import SnapshotWorld, world_state
from cobench.scenarios.node_kinds import ExecutiveNodeOptions
from cobench.scenarios.robot import ROBOT, plans_of, robot_executive, social_force_params
from cobench.scene import layout


def start_executive(
    bus: Bus,
    config: ScenarioConfig,
    journal: Path | None = None,
    manager: ServerVerifier | None = None,
) -> ExecutiveHost:
    """Serve the scenario robot's executive on ``bus`` (the task tree manager must be up).

    With ``journal``, every tick and every answer it acts on are journaled there; started
    again on the journal of a dead executive, it makes that one's ticks again first and
    goes on where it was (``JournalError`` if the journal is of another episode,
    ``RuntimeError`` if the manager is not the one the journal saw). With ``manager`` (its
    public key), only the manager's signed answers are taken."""
    journaled = None
    if journal is not None:
        journaled = JournalBus(bus, journal, {"node": "executive", **summary(config)})
    opened: list[Any] = [] if journaled is None else [journaled]
    try:
        if journaled is not None and journaled.resumed:
            check_same_manager(journaled, lambda: manager_version(bus, STARTUP, manager))
        host = _serve_executive(bus, config, journaled, manager, opened)
    except BaseException:
        for part in reversed(opened):  # nothing half-built outlives a failed start
            part.close()
        raise
    if host.resumed:
        print(
            f"executive: made {host.resumed} ticks again; serving from tick {host.resumed + 1}",
            flush=True,
        )
    return host


def _serve_executive(
    bus: Bus,
    config: ScenarioConfig,
    journaled: JournalBus | None,
    manager: ServerVerifier | None,
    opened: list[Any],
) -> ExecutiveHost:
    """Build the executive's parts (each added to ``opened`` as it is made), then start it."""
    calls: Bus = bus if journaled is None else journaled
    ids = None if journaled is None else journaled.request_ids()
    client = TaskTreeClient(calls, manager=manager)
    tree = PatientTaskTree(client, patience=STARTUP, request_ids=ids)
    plans = plans_of(tree.snapshot())
    feed = None if config.policy is Policy.RANDOM else ForceFeed(bus, HUMAN, journal=journaled)
    if feed is not None:
        opened.append(feed)
    opened.append(HeartbeatThread(bus).start())

    def build(arms: Mapping[str, RemoteArm], world: dict[str, Any]) -> Any:
        return robot_executive(
            config, tree, plans, arms, SnapshotWorld(world), lambda: world_state(world)
        )

    host = ExecutiveHost(
        bus,
        ROBOT,
        layout.ARM_NAMES,
        build,
        tree,
        force=None if feed is None else feed.at,
        status={"config": summary(config)},
        journal=journaled,
    )
    resumed = journaled is not None and journaled.resumed
    decisions = DecisionPublisher(
        calls, host, social_force_params(config), history=bus if resumed else None
    )
    opened.append(decisions)
    close = host.close
    opened.append(host)

    def close_all() -> None:
        close()
        for part in reversed(opened[:-1]):
            part.close()

    host.close = close_all  # type: ignore[method-assign]
    if journaled is not None and journaled.resumed:
        print(f"executive: resuming the episode from {journaled.path}", flush=True)
    host.start()
    return host


class DecisionPublisher:
    """Publishes each of the executive's decisions on ``/planner/decision`` and, with the
    observation it was made from, on ``/planner/observation``, the hand samples of its force
    window included (as an embedded recorded run does), so ``cobench record`` on the bus and
    then ``cobench replay`` make the distributed run's decisions again.

    The samples come from ``/hand/position``; before publishing, it waits (up to
    ``timeout``) for the tick's newest sample, which the simulator published before the tick
    (unless it is a restarted executive and the sample went out before it listened). Given
    a ``history`` bus (a restarted executive), it first asks there for the samples the
    simulator kept (``/hand/position/history``), so its first windows are whole.
    """

    def __init__(
        self,
        bus: Bus,
        host: ExecutiveHost,
        params: Any,
        *,
        timeout: float = 3.0,
        history: Bus | None = None,
    ) -> None:
        self.bus = bus
        self.host = host
        self.timeout = timeout
        self.windows = HandWindows(params)
        self._arrived = threading.Condition()
        self._subscription = bus.subscribe(HAND_TOPIC, self._on_hand)
        if history is not None:  # not through the journal: the samples are not an answer
            kept = sorted(fetch_hand_history(history, HAND_TOPIC) or [], key=lambda s: s.t)
            with self._arrived:
                for sample in kept:
                    newest = self.windows.newest(HUMAN)
                    if newest is None or sample.t > newest:
                        self.windows.add(HUMAN, sample.t, sample.position()[:2])
        host.executive.on_decision = self.publish

    def close(self) -> None:
        """Stop publishing."""
        self._subscription.close()
        if self.host.executive.on_decision == self.publish:
            self.host.executive.on_decision = None

    def _on_hand(self, payload: bytes) -> None:
        try:
            hand = decode_hand_position(payload)
        except MessageError:
            return
        with self._arrived:
            newest = self.windows.newest(HUMAN)
            if newest is not None and hand.t <= newest:
                return  # a restarted simulator sending its tick again: had it
            self.windows.add(HUMAN, hand.t, hand.position()[:2])
            self._arrived.notify_all()

    def publish(self, observation: Observation, decision: Decision) -> None:
        """The decision, and its observation with the force as the samples it came from."""
        request, first = self.host.request, self.host.first
        wanted = None if request is None else request.sample_t
        # A restarted executive: the samples up to its first tick's went out before it listened.
        before_us = first.sample_t if first is not None and first.seq > 1 else None
        if wanted is not None and before_us is not None and wanted <= before_us:
            wanted = None

        def arrived() -> bool:
            newest = self.windows.newest(HUMAN)
            return wanted is None or (newest is not None and newest >= wanted)

        with self._arrived:  # a resumed tick's samples went out long ago: no wait
            self._arrived.wait_for(arrived, 0.0 if self.host.replaying else self.timeout)
            force = force_record(observation, self.windows)
        publish_decision(self.bus, observation, decision, force)


def run_executive_node(options: ExecutiveNodeOptions) -> int:
    """The executive node until SIGINT or SIGTERM."""
    from cobench.runtime.nodes.serve import NodeHandle, serve

    holder: dict[str, ScenarioConfig] = {}

    def check() -> None:
        holder["config"] = config_of(options.episode)
        if options.journal is not None and not options.journal.parent.is_dir():
            raise ValueError(f"--journal: no folder {options.journal.parent}")

    def start(bus: Bus, stop: threading.Event) -> NodeHandle:
        host = start_executive(bus, holder["config"], options.journal, options.bus.manager())
        return NodeHandle(host.close)

    describe = f"{options.episode.scenario} robot executive"
    return serve("executive", options.bus, start, describe, check)
