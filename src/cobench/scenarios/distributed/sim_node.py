"""The simulator node (``cobench node sim``): the workbench, the simulated person and the
episode's bookkeeping; the clock of a distributed run. It plays the one episode loop
(:meth:`~cobench.scenarios.episode.Episode.run`), publishing ``/clock`` and the hand.

It steps the arms, so it owns their emergency stop (docs/safety.md): ``/emergency_stop`` (and
``SIGUSR1`` to the node) engages it, ``/emergency_stop/release`` releases it by a person's
name, ``/emergency_stop/state`` says where it is. While it is engaged the episode holds
every arm where it stopped whatever command states the executive sends back, and the
executive node, which mirrors the state, holds its executions too. It does not watch the
executive's heartbeat: in lockstep the simulator steps nothing until the executive answers
the tick, so a lost executive stops the world already, and one restarted under ``cobench
launch`` goes on with the episode. A stop is not journaled: an episode resumed from the
journal replays without it."""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobench.robot.estop import EStopLatch, EStopTransition
from cobench.runtime.bus import Bus, ServiceUnavailableError
from cobench.runtime.clock import CLOCK_TOPIC, clock_message
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.distributed import (
    JournalBus,
    JournalDivergenceError,
    RemoteExecutive,
    check_same_manager,
    has_ended,
    manager_version,
    status_service,
)
from cobench.runtime.executive.emergency import EmergencyStopNode, install_stop_signal
from cobench.runtime.identity import ServerVerifier
from cobench.runtime.nodes.hand_history import HandHistory, serve_hand_history
from cobench.runtime.nodes.messages import (
    HAND_TOPIC,
    HandPosition,
    Header,
    Point,
    SocialForceMessage,
    Time,
    social_force_topic,
)
from cobench.runtime.recording.topics import RECORDER_STATUS
from cobench.scenarios.config import Policy, ScenarioConfig, ScenarioResult
from cobench.scenarios.distributed.arguments import (
    HUMAN,
    STARTUP,
    config_of,
    summary,
)
from cobench.scenarios.distributed.world import world_message
from cobench.scenarios.episode import Episode
from cobench.scenarios.node_kinds import SimNodeOptions
from cobench.scenarios.robot import ROBOT
from cobench.scene import layout

FloatArray = NDArray[np.float64]


class SimRun:
    """The simulator's episode on a bus with the other nodes: waits for them, plays the
    episode tick by tick, publishing ``/clock`` and the hand, and keeps the result.

    Args:
        bus: the bus the other nodes are on.
        config: the episode.
        startup: seconds to wait for the other nodes.
        journal: the episode's journal (:class:`~cobench.runtime.distributed.JournalBus`):
            a simulator started again on it replays the episode to where the last one
            died and goes on. None: no journal, a dead simulator's episode is lost.
        recorder: wait for ``cobench record`` (its ``/recorder/status``) before the first
            tick, so the recording has the episode from its start.
        manager: the task tree manager's public key: only its signed answers are taken.
    """

    def __init__(
        self,
        bus: Bus,
        config: ScenarioConfig,
        *,
        startup: float = STARTUP,
        journal: Path | None = None,
        recorder: bool = False,
        manager: ServerVerifier | None = None,
    ) -> None:
        self.bus = bus
        self.manager = manager
        self.config = config
        self.startup = startup
        self.journal = journal
        self.recorder = recorder
        self.result: ScenarioResult | None = None
        self.error: str | None = None
        self._stop = threading.Event()
        self.estop = EStopLatch()
        """The emergency stop the simulated arms obey."""
        self.estop_node = EmergencyStopNode(bus, self.estop, owner="sim", watch_heartbeat=False)

    def stop(self) -> None:
        """End the episode at the next tick."""
        self._stop.set()

    def engage(self, source: str) -> EStopTransition:
        """Engage the emergency stop from ``source``: the arms stop at the next tick."""
        return self.estop_node.engage(source)

    def release(self, by: str) -> EStopTransition:
        """Release the emergency stop by the person ``by``; ``ValueError`` without one."""
        return self.estop_node.release(by)

    def wait_for_nodes(self, *, resumed: bool = False) -> None:
        """Until the manager (with a fresh tree), the executive (running this episode) and,
        unless the policy needs no force, the social force node answer; ``RuntimeError``
        saying which did not. Resuming an episode, only the executive is waited for (the
        tree is not fresh, and the social force node follows the clock already)."""
        deadline = time.monotonic() + self.startup
        if not resumed:
            self._fresh_tree()
        status = self._executive_status(deadline)
        wanted = summary(self.config)
        if status.get("config") != wanted:
            raise RuntimeError(
                f"the executive node runs {status.get('config')}, this simulator {wanted}: "
                "start both with the same scenario arguments"
            )
        if self.config.policy is not Policy.RANDOM and not resumed:
            self._social_force_ready(deadline)
        if self.recorder and not resumed:
            self._answered(RECORDER_STATUS, "no recorder (cobench record)", deadline)

    def _same_manager(self, journal: JournalBus) -> None:
        """Resuming: the manager must have the tree the journal saw (not a fresh one)."""
        check_same_manager(journal, self._manager_version)

    def _manager_version(self) -> int:
        return manager_version(self.bus, self.startup, self.manager)

    def _fresh_tree(self) -> None:
        version = self._manager_version()
        if version != 0:
            raise RuntimeError(
                f"the task tree manager's tree is at version {version}, not fresh: start it "
                "with a new --db for a new episode"
            )

    def _executive_status(self, deadline: float) -> dict[str, Any]:
        return self._answered(status_service(ROBOT), "no executive node", deadline)

    def _answered(self, service: str, who: str, deadline: float) -> dict[str, Any]:
        """The answer of ``service``, asked until ``deadline``; ``RuntimeError`` naming
        ``who`` did not answer."""
        while True:
            try:
                status: dict[str, Any] = decode(self.bus.call(service, b"{}", 2.0))
                return status
            except (ServiceUnavailableError, MessageError):
                if time.monotonic() >= deadline or self._stop.is_set():
                    raise RuntimeError(
                        f"{who} answered {service} within {self.startup:g} s"
                    ) from None

    def _social_force_ready(self, deadline: float) -> None:
        """Publish ``/clock`` 0 until the social force node answers with its estimate."""
        seen = threading.Event()

        def on_force(payload: bytes) -> None:
            try:
                if decode(payload, SocialForceMessage).t == 0.0:
                    seen.set()
            except MessageError:
                pass

        subscription = self.bus.subscribe(social_force_topic(HUMAN), on_force)
        try:
            while not seen.wait(0.1):
                if time.monotonic() >= deadline or self._stop.is_set():
                    raise RuntimeError(
                        f"no social force node (--sim-time) answered /clock within "
                        f"{self.startup:g} s"
                    )
                self.bus.publish(CLOCK_TOPIC, clock_message(0.0))
        finally:
            subscription.close()

    def run(self, keep: Callable[[ScenarioResult], None] | None = None) -> ScenarioResult:
        """Wait for the nodes, play the episode (or resume it from the journal) and return
        its result, given to ``keep`` first (the sim node writes it): only then is the
        journal marked ended, so a simulator killed before it was kept plays it again."""
        journal = None
        if self.journal is not None:
            journal = JournalBus(self.bus, self.journal, summary(self.config))
        self.estop_node.start()  # on the bus itself: a stop is no answer to journal
        try:
            result = self._play(journal)
            if keep is not None:
                keep(result)
            if journal is not None and not self._stop.is_set():
                journal.end()
            return result
        finally:
            self.estop_node.close()
            if journal is not None:
                journal.close()

    def _play(self, journal: JournalBus | None) -> ScenarioResult:
        resumed = journal is not None and journal.resumed
        self.wait_for_nodes(resumed=resumed)
        bus: Bus = self.bus if journal is None else journal
        if journal is not None and resumed:
            self._same_manager(journal)
            print(
                f"sim: resuming the episode: replaying the {journal.replayed} answers of "
                f"{journal.path}",
                flush=True,
            )
        else:
            print("sim: every node answered; playing the episode", flush=True)

        def robot(episode: Episode) -> RemoteExecutive:
            def sample_time() -> float | None:
                last = episode.last_sample
                return None if last is None else last[0]

            return RemoteExecutive(
                bus,
                ROBOT,
                {arm: episode.bench.arm(arm) for arm in layout.ARM_NAMES},
                lambda: world_message(episode.bench),
                sample_time,
                lambda: episode.bench.time,
            )

        episode = Episode(
            self.config,
            None,
            bus=bus,
            robot=robot,
            request_ids=None if journal is None else journal.request_ids(),
            manager=self.manager,
            estop=self.estop,
        )
        replaying = resumed
        history = HandHistory()  # a replay fills it again: it is the dead simulator's
        serving = serve_hand_history(self.bus, history)

        def on_tick(t: float) -> None:
            nonlocal replaying
            if replaying and journal is not None and not journal.replaying:
                replaying = False
                print(f"sim: replayed the episode to t={t:.2f} s; live again", flush=True)
            bus.publish(CLOCK_TOPIC, clock_message(t))

        try:
            episode.on_tick = on_tick

            def publish_sample(agent: str, t: float, xy: FloatArray) -> None:
                z = float(episode.bench.hand_position()[2])
                hand = HandPosition(
                    header=Header(stamp=Time.from_seconds(t)),
                    point=Point(float(xy[0]), float(xy[1]), z),
                    confidence=1.0,
                    stale=False,
                )
                history.add(hand)
                bus.publish(HAND_TOPIC, encode(hand))

            episode.on_sample = publish_sample
            result = episode.run(stop=self._stop)
            if journal is not None and journal.replaying and not self._stop.is_set():
                raise JournalDivergenceError(
                    f"the episode ended with answers of {journal.path} left over: this "
                    "simulator did not replay the episode it journaled"
                )
            self.result = result
            return result
        finally:
            serving.close()
            episode.close()


def run_sim_node(options: SimNodeOptions) -> int:
    """The sim node until its episode ends (exit 0), fails (exit 1) or is stopped."""
    from cobench.runtime.nodes.serve import NodeHandle, serve

    holder: dict[str, Any] = {}

    def check() -> None:
        holder["config"] = config_of(options.episode)
        if options.result is not None and not options.result.parent.is_dir():
            raise ValueError(f"--result: no folder {options.result.parent}")
        if options.journal is not None and not options.journal.parent.is_dir():
            raise ValueError(f"--journal: no folder {options.journal.parent}")

    def start(bus: Bus, stop: threading.Event) -> NodeHandle:
        run = SimRun(
            bus,
            holder["config"],
            journal=options.journal,
            recorder=options.wait_for_recorder,
            manager=options.bus.manager(),
        )
        holder["run"] = run
        restore = install_stop_signal(lambda: run.engage("signal"))
        done = threading.Event()

        def keep(result: ScenarioResult) -> None:
            if options.result is not None:
                _write_atomically(options.result, json.dumps(result.to_dict()))

        def play() -> None:
            try:
                result = run.run(keep)
                verdict = "completed" if result.completed else "did not complete"
                print(f"sim: episode {verdict} at {result.sim_time:.2f} s", flush=True)
            except Exception as error:
                run.error = str(error)
                print(f"cobench node sim: {error}", file=sys.stderr, flush=True)
            finally:
                done.set()

        thread = threading.Thread(target=play, name="episode", daemon=True)
        thread.start()

        def close() -> None:
            run.stop()
            thread.join(timeout=30.0)
            restore()

        return NodeHandle(close, done)

    if _ended_already(options):
        print(
            f"sim: the episode of {options.journal} had ended and its result is in "
            f"{options.result}: nothing left to play",
            flush=True,
        )
        return 0
    describe = f"{options.episode.scenario} workbench, the clock"
    code = serve("sim", options.bus, start, describe, check)
    run = holder.get("run")
    if code == 0 and run is not None and (run.error is not None or run.result is None):
        return 1
    return code


def _ended_already(options: SimNodeOptions) -> bool:
    """Whether this simulator is a restart of one killed after it kept its episode's result
    and marked the journal ended (and before it exited)."""
    if options.journal is None or options.result is None or not options.result.is_file():
        return False
    try:
        config = config_of(options.episode)
    except ValueError:
        return False  # the node's own check says what is wrong
    return has_ended(options.journal, summary(config))


def _write_atomically(path: Path, text: str) -> None:
    partial = path.with_name(path.name + ".partial")
    partial.write_text(text + "\n")
    os.replace(partial, path)
