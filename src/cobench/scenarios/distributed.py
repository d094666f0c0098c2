"""A scenario with every part in its own process: ``cobench run fig4|fig5|fig6 --distributed``.

Four nodes on a Zenoh bus, each a ``cobench node`` process under the launcher's supervisor
(:class:`cobench.runtime.launch.supervisor.Supervisor`):

- ``taskmanager``: the task tree manager, its SQLite file in a temporary folder;
- ``social-force --sim-time``: the human's social force from the hand samples, an estimate
  at every ``/clock`` tick (not for the random baseline, which decides on no force);
- ``executive``: the robot's cooperative executive (:func:`robot_executive`), driving the
  simulator's arms through the lockstep call (:mod:`cobench.runtime.distributed.lockstep`);
- ``sim``: the workbench (MuJoCo), the scripted human and the episode's bookkeeping. It is
  the clock: each tick it publishes ``/clock``, then the hand sample (``/hand/position``),
  then steps the executive; the task tree it reaches over the bus like everyone else.

Because the simulator waits for the executive at every tick, and the executive decides on the
social force node's estimate for exactly that tick, the episode is the embedded one to the
bit: the same seed gives the same JSON, plus ``"processes"`` (one entry per node process).
A node killed mid-run stops the world until the supervisor has it back: the manager comes
back from SQLite (requests asked again under their ids), a new executive reconciles
(:class:`~cobench.runtime.distributed.ExecutiveHost`), a new social force node starts from
an empty window. The simulator holds the world, but it journals every answer it gets
(:class:`~cobench.runtime.distributed.JournalBus`): started again (it restarts only after a
crash, never after a failure it reported), it replays the episode from the journal to where
the dead one was and goes on, so the episode is unchanged there too.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from cobench.planning import Decision, Observation
from cobench.runtime.bus import Bus, ServiceUnavailableError
from cobench.runtime.clock import CLOCK_TOPIC, clock_message
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.distributed import (
    ExecutiveHost,
    ForceFeed,
    JournalBus,
    JournalDivergenceError,
    PatientTaskTree,
    RemoteArm,
    RemoteExecutive,
    status_service,
)
from cobench.runtime.nodes.messages import (
    HAND_TOPIC,
    HandPosition,
    Header,
    Point,
    SocialForceMessage,
    Time,
    decode_hand_position,
    social_force_topic,
)
from cobench.runtime.recording.observation import HandWindows, publish_decision
from cobench.runtime.recording.publisher import force_record
from cobench.runtime.recording.topics import DEFAULT_RECORD_TOPICS, RECORDER_STATUS
from cobench.runtime.tasktree.client import TaskTreeClient
from cobench.runtime.tasktree.manager import ADJUST, GET
from cobench.runtime.tasktree.messages import AdjustReply, GetReply
from cobench.scenarios.config import Policy, ScenarioConfig, ScenarioResult
from cobench.scenarios.episode import Episode
from cobench.scenarios.node_kinds import EpisodeOptions, ExecutiveNodeOptions, SimNodeOptions
from cobench.scenarios.robot import ROBOT, TASK, plans_of, robot_executive, social_force_params
from cobench.scene import layout
from cobench.scene.predicates import WorldState
from cobench.sim.workbench import Workbench

FloatArray = NDArray[np.float64]

HUMAN = "human"

STARTUP = 60.0
"""Seconds the simulator waits for the other nodes to come up."""

SIM_RESTARTS = 3
"""Crashes of the sim node a distributed run comes back from; one more ends it (a crash that
comes back every time, in the replay, would otherwise hold the run open for ever)."""


# -- the scenario's configuration on a command line --------------------------------------------


def scenario_arguments(config: ScenarioConfig) -> list[str]:
    """The command-line form of ``config`` (its variation and dropout must be the defaults)."""
    if (
        config.hand_dropout is not None
        or config.variation.to_dict() != type(config.variation)().to_dict()
    ):
        raise ValueError("a distributed run plays the nominal human: no variation, no dropout")
    args = [config.scenario, "--seed", str(config.seed), "--policy", config.policy.value]
    args += ["--max-time", repr(config.max_time)]
    if config.order is not None:
        args += ["--order", ",".join(config.order)]
    return args


def config_of(args: EpisodeOptions) -> ScenarioConfig:
    """The episode the arguments describe; ``ValueError`` if they are inconsistent."""
    order = None
    if args.order is not None:
        order = tuple(part.strip() for part in args.order.split(",") if part.strip())
    return ScenarioConfig(
        args.scenario,
        seed=args.seed,
        policy=Policy(args.policy),
        order=order,
        max_time=args.max_time,
    )


def _summary(config: ScenarioConfig) -> dict[str, Any]:
    return {
        "scenario": config.scenario,
        "seed": config.seed,
        "policy": config.policy.value,
        "order": None if config.order is None else list(config.order),
        "max_time": config.max_time,
    }


# -- the world as it crosses the bus -------------------------------------------------------------


def world_message(bench: Workbench) -> dict[str, Any]:
    """The world the executive reads, now (JSON; every float exact)."""
    state = bench.state()

    def lists(mapping: Mapping[str, FloatArray]) -> dict[str, list[float]]:
        return {name: [float(v) for v in value] for name, value in mapping.items()}

    return {
        "t": state.t,
        "blocks": lists(state.blocks),
        "block_quats": lists(state.block_quats),
        "end_effectors": lists(state.end_effectors),
        "hand": [float(v) for v in state.hand],
    }


def world_state(world: Mapping[str, Any]) -> WorldState:
    """The ``WorldState`` of a :func:`world_message`."""

    def arrays(mapping: Mapping[str, list[float]]) -> dict[str, FloatArray]:
        return {name: np.array(value, dtype=np.float64) for name, value in mapping.items()}

    return WorldState(
        t=float(world["t"]),
        blocks=arrays(world["blocks"]),
        block_quats=arrays(world["block_quats"]),
        end_effectors=arrays(world["end_effectors"]),
        hand=np.array(world["hand"], dtype=np.float64),
    )


class SnapshotWorld:
    """The blocks of the latest tick's world, as a ``cobench.skills.features.World``."""

    def __init__(self, world: Mapping[str, Any]) -> None:
        self.world = world

    def object_position(self, name: str) -> FloatArray:
        """Centre of block ``name`` (m); ``KeyError`` listing the blocks if unknown."""
        blocks = self.world.get("blocks", {})
        if name not in blocks:
            raise KeyError(f"no object {name!r} in the world; the blocks are {sorted(blocks)}")
        return np.array(blocks[name], dtype=np.float64)


# -- the executive node ------------------------------------------------------------------------


def start_executive(bus: Bus, config: ScenarioConfig) -> ExecutiveHost:
    """Serve the scenario robot's executive on ``bus`` (the task tree manager must be up)."""
    tree = PatientTaskTree(TaskTreeClient(bus), patience=STARTUP)
    plans = plans_of(tree.snapshot())
    feed = None if config.policy is Policy.RANDOM else ForceFeed(bus, HUMAN)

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
        status={"config": _summary(config)},
    )
    decisions = DecisionPublisher(bus, host, social_force_params(config))
    close = host.close

    def close_all() -> None:
        close()
        decisions.close()
        if feed is not None:
            feed.close()

    host.close = close_all  # type: ignore[method-assign]
    return host


class DecisionPublisher:
    """Publishes each of the executive's decisions on ``/planner/decision`` and, with the
    observation it was made from, on ``/planner/observation``, the hand samples of its force
    window included (as an embedded recorded run does), so ``cobench record`` on the bus and
    then ``cobench replay`` make the distributed run's decisions again.

    The samples come from ``/hand/position``; before publishing, it waits (up to
    ``timeout``) for the tick's newest sample, which the simulator published before the tick
    (unless it is a restarted executive and the sample went out before it listened).
    """

    def __init__(self, bus: Bus, host: ExecutiveHost, params: Any, *, timeout: float = 3.0) -> None:
        self.bus = bus
        self.host = host
        self.timeout = timeout
        self.windows = HandWindows(params)
        self._arrived = threading.Condition()
        self._subscription = bus.subscribe(HAND_TOPIC, self._on_hand)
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

        with self._arrived:
            self._arrived.wait_for(arrived, self.timeout)
            force = force_record(observation, self.windows)
        publish_decision(self.bus, observation, decision, force)


# -- the simulator node ------------------------------------------------------------------------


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
    """

    def __init__(
        self,
        bus: Bus,
        config: ScenarioConfig,
        *,
        startup: float = STARTUP,
        journal: Path | None = None,
        recorder: bool = False,
    ) -> None:
        self.bus = bus
        self.config = config
        self.startup = startup
        self.journal = journal
        self.recorder = recorder
        self.result: ScenarioResult | None = None
        self.error: str | None = None
        self._stop = threading.Event()

    def stop(self) -> None:
        """End the episode at the next tick."""
        self._stop.set()

    def wait_for_nodes(self, *, resumed: bool = False) -> None:
        """Until the manager (with a fresh tree), the executive (running this episode) and,
        unless the policy needs no force, the social force node answer; ``RuntimeError``
        saying which did not. Resuming an episode, only the executive is waited for (the
        tree is not fresh, and the social force node follows the clock already)."""
        deadline = time.monotonic() + self.startup
        if not resumed:
            self._fresh_tree()
        status = self._executive_status(deadline)
        wanted = _summary(self.config)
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
        """Resuming: the manager must have the tree the journal saw (not a fresh one);
        ``RuntimeError`` if it is behind the last version the journal was answered."""
        adjusted = (decode(answer, AdjustReply) for answer in journal.answers(ADJUST))
        read = (decode(answer, GetReply) for answer in journal.answers(GET))
        versions = [reply.version for reply in adjusted if reply.ok]
        versions += [int(reply.snapshot["version"]) for reply in read if reply.ok]
        if not versions:
            return
        version = self._manager_version()
        if version < max(versions):
            raise RuntimeError(
                f"the task tree manager's tree is at version {version}, but this episode's "
                f"journal ({journal.path}) saw it at version {max(versions)}: it is not the "
                "manager the episode ran with (a new --db?); give a new --journal for a new "
                "episode"
            )

    def _manager_version(self) -> int:
        """The version of the manager's tree, asked patiently (it may be starting)."""
        tree = PatientTaskTree(TaskTreeClient(self.bus), patience=self.startup)
        try:
            return int(tree.snapshot()["version"])
        finally:
            tree.close()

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
            journal = JournalBus(self.bus, self.journal, _summary(self.config))
        try:
            result = self._play(journal)
            if keep is not None:
                keep(result)
            if journal is not None and not self._stop.is_set():
                journal.end()
            return result
        finally:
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
        )
        replaying = resumed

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
                bus.publish(HAND_TOPIC, encode(hand))

            episode.on_sample = publish_sample
            while not self._stop.is_set() and episode.step():
                pass
            if journal is not None and journal.replaying and not self._stop.is_set():
                raise JournalDivergenceError(
                    f"the episode ended with answers of {journal.path} left over: this "
                    "simulator did not replay the episode it journaled"
                )
            self.result = episode.result()
            return self.result
        finally:
            episode.close()


# -- the two node kinds ------------------------------------------------------------------------


def run_executive_node(options: ExecutiveNodeOptions) -> int:
    """The executive node until SIGINT or SIGTERM."""
    from cobench.runtime.nodes.serve import NodeHandle, serve

    holder: dict[str, ScenarioConfig] = {}

    def check() -> None:
        holder["config"] = config_of(options.episode)

    def start(bus: Bus, stop: threading.Event) -> NodeHandle:
        host = start_executive(bus, holder["config"])
        return NodeHandle(host.close)

    describe = f"{options.episode.scenario} robot executive"
    return serve("executive", options.bus, start, describe, check)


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
            bus, holder["config"], journal=options.journal, recorder=options.wait_for_recorder
        )
        holder["run"] = run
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

        return NodeHandle(close, done)

    describe = f"{options.episode.scenario} workbench, the clock"
    code = serve("sim", options.bus, start, describe, check)
    run = holder.get("run")
    if code == 0 and run is not None and (run.error is not None or run.result is None):
        return 1
    return code


def _write_atomically(path: Path, text: str) -> None:
    partial = path.with_name(path.name + ".partial")
    partial.write_text(text + "\n")
    os.replace(partial, path)


# -- cobench run --distributed -----------------------------------------------------------------


def free_port() -> int:
    """A free TCP port on loopback (for the launcher's seed endpoint)."""
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def run_distributed(
    config: ScenarioConfig, *, log: IO[str] | None = None, record: Path | None = None
) -> dict[str, Any]:
    """Play ``config`` with each node in its own process; the ``cobench run --json`` object
    plus ``"processes"``. The nodes' log lines (``[name] ...``) go to ``log`` (stderr).
    With ``record`` (an ``.mcap`` path), a ``cobench record --sim-time`` process records the
    bus from before the first tick (``RecordingError`` at once if it cannot be written).
    ``RuntimeError`` if the episode did not run to its end (the simulator failed)."""
    from cobench.runtime.launch.spec import LaunchSpec, NodeSpec, Restart, kind_command
    from cobench.runtime.launch.supervisor import Supervisor
    from cobench.runtime.signals import stop_on_signals

    stream = sys.stderr if log is None else log
    arguments = scenario_arguments(config)
    if record is not None:
        from cobench.runtime.recording import check_output

        record = check_output(record).resolve()
    with tempfile.TemporaryDirectory(prefix="cobench-distributed-") as folder:
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        database = Path(folder) / f"{TASK}.taskdb"
        result_path = Path(folder) / "result.json"

        def node(
            name: str,
            args: list[str],
            restart: Restart = Restart.ON_FAILURE,
            max_restarts: int | None = None,
        ) -> NodeSpec:
            argv = kind_command(name, args, endpoint)
            return NodeSpec(name, argv, restart, kind=name, max_restarts=max_restarts)

        nodes = [node("taskmanager", ["--db", str(database), "--task", TASK])]
        if config.policy is not Policy.RANDOM:
            lead = social_force_params(config).lead
            nodes.append(node("social-force", ["--sim-time", "--lead", repr(lead)]))
        nodes.append(node("executive", arguments))
        journal = Path(folder) / "sim.journal"
        sim_args = [*arguments, "--result", str(result_path), "--journal", str(journal)]
        if record is not None:
            nodes.append(_recorder(record, endpoint))
            sim_args.append("--wait-for-recorder")
        nodes.append(node("sim", sim_args, Restart.ON_CRASH, SIM_RESTARTS))
        spec = LaunchSpec(tuple(nodes), endpoint=endpoint, source="cobench run --distributed")
        supervisor = Supervisor(spec, out=stream, err=stream, finish_with="sim")
        with stop_on_signals(also=supervisor.stop):
            code = supervisor.run()
        if code != 0 or not result_path.exists():
            raise RuntimeError(
                "the distributed episode did not run to its end (the sim node failed; its "
                "log lines above start with [sim])"
            )
        result: dict[str, Any] = json.loads(result_path.read_text())
    result["processes"] = supervisor.processes()
    recorder = [p for p in result["processes"] if p["name"] == "recorder"]
    if recorder and (recorder[0]["exit"] != 0 or recorder[0]["restarts"]):
        raise RuntimeError(
            f"the recorder did not record the whole episode (it ended with exit "
            f"{recorder[0]['exit']} before the simulator; its log lines above start with "
            f"[recorder]): {record} is incomplete"
        )
    return result


def _recorder(path: Path, endpoint: str) -> Any:
    """The ``cobench record`` node of a recorded distributed run (not restarted: a new one
    would start the file again)."""
    from cobench.runtime.launch.spec import NodeSpec, Restart

    argv = [sys.executable, "-m", "cobench", "record", str(path), "--connect", endpoint]
    argv += ["--sim-time", "--topics", *DEFAULT_RECORD_TOPICS]
    return NodeSpec("recorder", tuple(argv), Restart.NEVER)
