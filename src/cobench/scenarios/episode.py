"""One scenario episode on the simulated workbench: :func:`run_scenario`.

Everything runs in this process and in simulated time, so an episode is deterministic: the
workbench (MuJoCo), the task tree manager (its SQLite file in a temporary folder) on an
in-process bus with a client for each agent, the scripted human, the human's social force
estimated from hand samples at the Kinect's 30 Hz, and the robot's cooperative executive
deciding at 20 Hz and controlling both arms at 100 Hz.

The hand samples are the simulator's hand position with the tracker's typical error added
(``HAND_NOISE``); the tracker itself (``cobench.perception``) is measured on rendered point
clouds by ``cobench eval tracker``, and rendering every frame would make experiments ten
times slower.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cobench.planning import Mode, RolePlanner, other_agents_force, read_task_view
from cobench.robot.controller import ArmController
from cobench.runtime.bus import Bus, InProcessBus
from cobench.runtime.clock import stamp_seconds
from cobench.runtime.executive import (
    ArmReading,
    CooperativeExecutive,
    ExecutiveParams,
    ExecutiveView,
    NodePlan,
    Senses,
    TaskTreePort,
    keyframe_positions,
    plan_nodes,
    zero_force,
)
from cobench.runtime.tasktree.client import TaskTreeClient
from cobench.runtime.tasktree.manager import TaskTreeManager
from cobench.runtime.tasktree.patient import PatientTaskTree
from cobench.runtime.tasktree.store import TaskStore
from cobench.scenarios.config import (
    CONFLICT_DISTANCE,
    EpisodeMetrics,
    Policy,
    ScenarioConfig,
    ScenarioResult,
)
from cobench.scenarios.humans import (
    FIG4_LESSONS,
    FIG6_LESSONS,
    HUMAN,
    Instructor,
    Partner,
    RemoteHuman,
    ScriptedHuman,
    Student,
)
from cobench.scene import layout, predicates
from cobench.sim.separation import ProximitySensor
from cobench.sim.skill_world import BenchWorld, arm_solver
from cobench.sim.workbench import Workbench
from cobench.skills.features import World, retarget
from cobench.skills.library import shipped_library
from cobench.socialforce import SocialForceField, SocialForceParams
from cobench.tasks import Status, TaskTree, load_task_definition, snapshot_node

ROBOT = "robot"
"""The robot's agent id."""

TASK = "construction"

TICK = 0.01
"""Control period (s)."""

HAND_PERIOD = 1.0 / 30.0
"""Hand samples arrive at the Kinect's frame rate."""

HAND_NOISE = 0.004
"""Standard deviation (m) of the hand samples' error (the tracker's median is 0.4 cm)."""

INTRUSION_RADIUS = 0.08
"""The hand within this distance (m, table plane) of a keyframe of the skill the robot is
executing is inside that skill's region."""

INTRUSION_MEMORY = 1.0
"""Seconds after the robot stops executing a skill during which its region still counts."""

ROBOT_START = {"fig4": 0.0, "fig5": 1.0, "fig6": 0.0}
"""When the robot's executive starts (s): in fig5 the partner is already at the table."""


def goal_check(state: Callable[[], predicates.WorldState]) -> Callable[[str], bool | None]:
    """The executive's ``confirm``: whether a construction skill node's goal holds in the
    world as ``state()`` gives it now (``None`` for a node without a predicate)."""
    checks: dict[str, Callable[[predicates.WorldState], bool]] = {
        "locate_blue": lambda s: predicates.block_reached(s, "right_arm", "blue_block", 0.09),
        "push_blue": predicates.bases_joined,
        "pickup_red": lambda s: predicates.block_lifted(s, "red_block"),
        "place_red": predicates.red_on_top,
    }

    def confirm(node: str) -> bool | None:
        check = checks.get(node)
        return None if check is None else check(state())

    return confirm


def lesson_order(config: ScenarioConfig) -> tuple[str, ...] | None:
    """What the robot teaches, in order (instructor), or its preferred order (``None``)."""
    if config.order is None and config.mode is Mode.INSTRUCTOR:
        return FIG6_LESSONS
    return config.order


def robot_executive(
    config: ScenarioConfig,
    tree: TaskTreePort,
    plans: Mapping[str, NodePlan],
    controllers: Mapping[str, ArmController],
    world: World,
    state: Callable[[], predicates.WorldState],
) -> CooperativeExecutive:
    """The scenario robot's executive, the same wherever it runs: in the episode's process
    or as its own node (``cobench node executive``). ``state`` gives the world predicates
    their snapshot; IK needs no simulator (:func:`arm_solver`)."""
    planner_mode = Mode.PEER if config.policy is Policy.RANDOM else config.mode
    params = ExecutiveParams(pause_when_stale=config.policy is not Policy.RANDOM, round_pause=1.5)
    rest = shipped_library().load("rest")
    return CooperativeExecutive(
        ROBOT,
        RolePlanner(planner_mode),
        tree,
        plans,
        controllers,
        world,
        {arm: arm_solver(arm) for arm in layout.ARM_NAMES},
        layout.arm_base_pose,
        {arm: retarget(rest, arm) for arm in layout.ARM_NAMES},
        confirm=goal_check(state),
        order=lesson_order(config),
        params=params,
        seed=config.seed,
    )


def social_force_params(config: ScenarioConfig) -> SocialForceParams:
    """The estimator's parameters for ``config`` (``lead = 2`` for the lead2 baseline)."""
    return SocialForceParams(lead=2.0 if config.policy is Policy.LEAD2 else 1.0)


def plans_of(snapshot: Mapping[str, Any]) -> dict[str, NodePlan]:
    """How the skill nodes of a construction task snapshot run with the shipped skills."""
    library = shipped_library()
    view = read_task_view(snapshot)
    skills = {leaf.skill: library.load(leaf.skill) for leaf in view.leaves.values()}
    return plan_nodes(view, skills)


def task_plans() -> dict[str, NodePlan]:
    """How the construction task's skill nodes run with the shipped skills."""
    return plans_of(TaskTree(load_task_definition(TASK)).snapshot())


RobotFactory = Callable[["Episode"], ExecutiveView]
"""Builds an episode's robot from the episode (its bench, bus and plans): a remote one, in
a distributed run."""


class Episode:
    """The parts of one episode and its loop, a tick at a time.

    ``run_scenario`` plays it to the end at once; the live demo steps it in real time and
    publishes what happens. Args:
        config: what to play.
        database: the task tree manager's SQLite file (an existing one is replaced).
        bus: the bus the manager serves on and the agents talk over (a fresh in-process
            bus by default; the demo shares its bus with the web gateway).
        human: ``"scripted"`` (the scenario's reactive human) or ``"remote"`` (the hand
            goes where :meth:`command_hand` says: a person at the browser).
        robot: builds the robot agent instead of the in-process executive (a distributed
            run's proxy of ``cobench node executive``); ``None``: the executive runs here.
        request_ids: the ids of the agents' task tree requests when the manager is another
            process (random by default; a resumable simulator's come from its journal).

    With ``database=None`` the episode starts no task tree manager: one must serve on
    ``bus`` already (``cobench node taskmanager``), with a fresh tree.
    """

    def __init__(
        self,
        config: ScenarioConfig,
        database: Path | None,
        *,
        bus: Bus | None = None,
        human: str = "scripted",
        robot: RobotFactory | None = None,
        request_ids: Callable[[], str] | None = None,
    ) -> None:
        if human not in ("scripted", "remote"):
            raise ValueError(f"human must be 'scripted' or 'remote', got {human!r}")
        if database is None and bus is None:
            raise ValueError("an episode without its own manager (database=None) needs a bus")
        try:
            self._build(config, database, bus, human, robot, request_ids)
        except BaseException:
            self.close()  # nothing half-built outlives a failed start
            raise

    def _build(
        self,
        config: ScenarioConfig,
        database: Path | None,
        bus: Bus | None,
        human: str,
        robot: RobotFactory | None,
        request_ids: Callable[[], str] | None,
    ) -> None:
        self.config = config
        seed = config.seed
        self.bench = bench = Workbench(seed=seed)
        for block, dx, dy in config.variation.block_shifts:
            bench.move_block(block, bench.block_position(block)[:2] + np.array([dx, dy]))
        bench.step(0.05)
        self.definition = load_task_definition(TASK)
        self.bus: Bus = InProcessBus() if bus is None else bus
        self._owns_bus = bus is None
        self.manager: TaskTreeManager | None = None
        if database is not None:
            database.unlink(missing_ok=True)
            for suffix in ("-wal", "-shm"):
                database.with_name(database.name + suffix).unlink(missing_ok=True)
            self.store = TaskStore(database, synchronous="NORMAL")
            self.manager = TaskTreeManager(self.definition, self.store, self.bus).start()
        self.robot_tree: TaskTreeClient | PatientTaskTree = TaskTreeClient(self.bus)
        self.human_tree: TaskTreeClient | PatientTaskTree = TaskTreeClient(self.bus)
        if self.manager is None:  # a manager in another process may restart: ask again
            self.robot_tree = PatientTaskTree(self.robot_tree, request_ids=request_ids)
            self.human_tree = PatientTaskTree(self.human_tree, request_ids=request_ids)
        self.plans = plans = plans_of(self._snapshot())
        world = BenchWorld(bench)
        self.world = world
        self.field = SocialForceField(social_force_params(config))
        self.lessons = lesson_order(config) or ()
        self.robot: ExecutiveView
        if robot is None:
            controllers = {arm: bench.arm(arm) for arm in layout.ARM_NAMES}
            self.robot = robot_executive(
                config, self.robot_tree, plans, controllers, world, bench.state
            )
        else:
            self.robot = robot(self)
        rng = np.random.default_rng([seed, 1])
        self.sample_rng = np.random.default_rng([seed, 2])

        def regions(node: str) -> np.ndarray:
            return keyframe_positions(plans[node], world, layout.arm_base_pose)

        self.regions = regions
        human_args = (bench, self.human_tree, regions, config.variation, rng)
        self.human: ScriptedHuman
        if human == "remote":
            self.human = RemoteHuman(*human_args)
        elif config.scenario == "fig4":
            self.human = Instructor(*human_args, lessons=FIG4_LESSONS)
        elif config.scenario == "fig5":
            self.human = Partner(*human_args)
        else:
            self.human = Student(*human_args, plans=plans)
        self.sensor = ProximitySensor(bench)
        self.events: list[dict[str, Any]] = []
        self.min_separation = math.inf
        self.conflicts = 0
        self.protective_stops = 0
        self.idle_time = 0.0
        self._near: set[str] = set()
        self._inside: set[str] = set()
        self._recent: dict[str, float] = {}
        self._last_sample = -math.inf
        self._last_hand: np.ndarray | None = None
        self._hand_speed = 0.0
        self.completed_at: float | None = None
        self._next_check = 0.0
        self.on_sample: Callable[[str, float, np.ndarray], None] | None = None
        """Called with every hand sample the social force field gets (agent, t, position):
        a recorder keeps them, so each decision's force can be rebuilt."""
        self.on_tick: Callable[[float], None] | None = None
        """Called with the time of every tick, right after the physics step (a distributed
        run publishes it on ``/clock``)."""

    def close(self) -> None:
        """Stop the manager and free the simulator (and the bus, if the episode made it).
        Safe on an episode whose construction failed half way."""
        for part in ("robot_tree", "human_tree"):
            client = self.__dict__.get(part)
            if client is not None:
                client.close()
        robot = self.__dict__.get("robot")
        if robot is not None and hasattr(robot, "close"):
            robot.close()
        for part, action in (("manager", "stop"), ("store", "close"), ("bench", "close")):
            thing = self.__dict__.get(part)
            if thing is not None:
                getattr(thing, action)()
        if self.__dict__.get("_owns_bus"):
            self.bus.close()

    def command_hand(self, position: Sequence[float]) -> None:
        """Where a remote human's hand should be (x, y, or x, y, z; m): applied at the next
        tick. ``ValueError`` if the episode's human is scripted or the point is outside the
        hand's reach."""
        if not isinstance(self.human, RemoteHuman):
            raise ValueError("this episode's human is scripted; start it with human='remote'")
        self.human.command(position)

    # -- the loop ------------------------------------------------------------------------

    @property
    def last_sample(self) -> tuple[float, np.ndarray] | None:
        """(time, position) of the newest hand sample the robot received, if any."""
        if self._last_hand is None:
            return None
        return self._last_sample, self._last_hand

    @property
    def finished(self) -> bool:
        """Whether the episode ended: completed, or out of time."""
        return self.completed_at is not None or self.bench.time >= self.config.max_time

    def run(self) -> ScenarioResult:
        """Play to the end and return the result."""
        while self.step():
            pass
        return self.result()

    def step(self) -> bool:
        """One control tick (10 ms of simulated time); False once the episode has ended."""
        if self.finished:
            return False
        config, bench = self.config, self.bench
        bench.step(TICK)
        t = stamp_seconds(bench.time)  # as every node on a bus sees it (runtime.clock)
        if self.on_tick is not None:
            self.on_tick(t)
        self.human.update(t, self.robot)
        self._drain_human()
        self._sample_hand(t)
        readings = self._measure(t)
        if t >= ROBOT_START[config.scenario]:
            force = (
                zero_force
                if config.policy is Policy.RANDOM
                else other_agents_force(self.field, ROBOT, now=t)
            )
            senses = Senses(
                t,
                force,
                hand_age=t - self._last_sample,
                hand_speed=self._hand_speed,
                arms=readings,
            )
            for event in self.robot.tick(senses):
                self.events.append(event)
                if event["type"] == "protective_stop":
                    self.protective_stops += 1
        self._intrusions(t)
        if not self._robot_working():
            self.idle_time += TICK
        if t >= self._next_check:
            self._next_check = t + 0.1
            if self._completed():
                self.completed_at = t
                self.events.append(
                    {
                        "t": round(t, 4),
                        "agent": "task_tree",
                        "type": "complete",
                        "node": self._goal_node(),
                    }
                )
                self._drain_human()
                return False
        return not self.finished

    def _drain_human(self) -> None:
        if self.human.events:
            self.events.extend(self.human.events)
            self.human.events.clear()

    def _sample_hand(self, t: float) -> None:
        if t - self._last_sample < HAND_PERIOD - 1e-9:
            return
        dropout = self.config.hand_dropout
        if dropout is not None and dropout[0] <= t < dropout[0] + dropout[1]:
            return
        hand = self.bench.hand_position()
        if self._last_hand is not None and math.isfinite(self._last_sample):
            self._hand_speed = float(
                np.linalg.norm(hand - self._last_hand) / (t - self._last_sample)
            )
        self._last_hand = hand
        self._last_sample = t
        noisy = hand[:2] + self.sample_rng.normal(0.0, HAND_NOISE, 2)
        self.field.add(HUMAN, t, noisy)
        if self.on_sample is not None:
            self.on_sample(HUMAN, t, noisy)

    def _measure(self, t: float) -> dict[str, ArmReading]:
        readings = {}
        for arm, reading in self.sensor.measure_all().items():
            readings[arm] = ArmReading(reading.separation, reading.speed)
            near = reading.moving and reading.separation < CONFLICT_DISTANCE
            if reading.moving:
                self.min_separation = min(self.min_separation, reading.separation)
            if near and arm not in self._near:
                self.conflicts += 1
                job = self.robot.job(arm)
                self.events.append(
                    {
                        "t": round(t, 4),
                        "agent": HUMAN,
                        "type": "conflict",
                        "node": None if job is None else job[1],
                        "arm": arm,
                        "separation": round(reading.separation, 4),
                    }
                )
            (self._near.add if near else self._near.discard)(arm)
        return readings

    def _robot_working(self) -> bool:
        for arm in layout.ARM_NAMES:
            job = self.robot.job(arm)
            if job is not None and job[0].value in ("task", "demo"):
                return True
        return False

    def _intrusions(self, t: float) -> None:
        """An ``intrusion`` event when the hand (as last sampled) enters the region of a skill
        node the robot executes, or executed less than ``INTRUSION_MEMORY`` ago (so a hand
        arriving just after the robot yielded still counts)."""
        for arm in layout.ARM_NAMES:
            job = self.robot.job(arm)
            if job is not None and job[0].value in ("task", "demo") and job[1] is not None:
                self._recent[job[1]] = t
        if self._last_hand is None or abs(self._last_sample - t) > 1e-9:
            return
        for node, seen in list(self._recent.items()):
            if t - seen > INTRUSION_MEMORY:
                del self._recent[node]
                self._inside.discard(node)
                continue
            points = self.regions(node)[:, :2]
            distance = float(np.min(np.linalg.norm(points - self._last_hand[:2], axis=1)))
            if distance > INTRUSION_RADIUS:
                self._inside.discard(node)
            elif node not in self._inside:
                self._inside.add(node)
                self.events.append(
                    {
                        "t": round(t, 4),
                        "agent": HUMAN,
                        "type": "intrusion",
                        "node": node,
                        "distance": round(distance, 4),
                    }
                )

    def _goal_node(self) -> str:
        return (
            str(self.definition.root.id) if self.config.mode is not Mode.INSTRUCTOR else "lessons"
        )

    def _snapshot(self) -> dict[str, Any]:
        """The task tree now: the manager's own, or the remote manager's."""
        if self.manager is not None:
            return self.manager.snapshot()
        return self.robot_tree.snapshot()

    def _completed(self) -> bool:
        snapshot = self._snapshot()
        if self.config.mode is Mode.INSTRUCTOR and self.config.policy is not Policy.RANDOM:
            return all(
                snapshot_node(snapshot, node)["status"] == Status.DONE.value
                for node in self.lessons
            )
        root_done = snapshot["root"]["status"] == Status.DONE.value
        return root_done and predicates.construction_done(self.bench.state())

    def result(self) -> ScenarioResult:
        """What happened so far (the whole episode once :attr:`finished`)."""
        self._drain_human()
        events = sorted(self.events, key=lambda e: e["t"])
        completed = self.completed_at is not None
        metrics = EpisodeMetrics(
            completed=completed,
            completion_time=self.completed_at,
            conflicts=self.conflicts,
            aborts=sum(1 for e in events if e["type"] == "abort"),
            protective_stops=self.protective_stops,
            idle_time=round(self.idle_time, 4),
            min_separation=self.min_separation,
            guided=_guided(events) if self.config.scenario == "fig4" else None,
            skills_run=sum(
                1 for e in events if e["type"] in ("skill_start", "stage") and e["agent"] == ROBOT
            ),
        )
        learned = tuple(self.robot.done_order) if self.config.mode is Mode.STUDENT else ()
        return ScenarioResult(
            config=self.config,
            completed=completed,
            sim_time=round(self.bench.time, 4),
            min_separation=self.min_separation,
            events=events,
            metrics=metrics,
            learned_order=learned,
        )


def _guided(events: list[dict[str, Any]]) -> float | None:
    """The fraction of the robot's skill starts that started the skill last gestured at."""
    last: str | None = None
    followed = started = 0
    for event in events:
        if event["type"] == "gesture" and event["agent"] == HUMAN:
            last = event["node"]
        elif event["type"] == "skill_start" and event["agent"] == ROBOT:
            started += 1
            followed += event["node"] == last
    return followed / started if started else None


def run_scenario(config: ScenarioConfig, *, record: str | Path | None = None) -> ScenarioResult:
    """Play one episode and return its result (deterministic for a given config).

    With ``record`` (an ``.mcap`` path), the episode also publishes its topics on its bus
    (hand, workbench state, social force, decisions with their observations, scenario and
    task tree events) and they are recorded there, in simulated time; the result is the same.
    A bad path raises ``RecordingError`` before the episode starts.
    """
    if record is not None:
        return _run_recorded(config, record)
    with tempfile.TemporaryDirectory(prefix="cobench-episode-") as folder:
        episode = Episode(config, Path(folder) / f"{TASK}.taskdb")
        try:
            return episode.run()
        finally:
            episode.close()


def _run_recorded(config: ScenarioConfig, path: str | Path) -> ScenarioResult:
    """``run_scenario`` with every topic recorded (see there)."""
    from cobench.runtime.recording import McapRecorder
    from cobench.runtime.recording.publisher import EpisodePublisher
    from cobench.runtime.recording.topics import EPISODE_TOPICS

    bus = InProcessBus()
    episodes: list[Episode] = []

    def clock() -> float:  # simulated time (0 while the episode is being built)
        return float(episodes[0].bench.time) if episodes else 0.0

    metadata = {"scenario": config.scenario, "seed": str(config.seed), "time": "simulated"}
    try:
        # subscribed before the episode exists, so the manager's first state is recorded
        recorder = McapRecorder(path, bus, EPISODE_TOPICS, clock=clock, metadata=metadata)
        try:
            with tempfile.TemporaryDirectory(prefix="cobench-episode-") as folder:
                episode = Episode(config, Path(folder) / f"{TASK}.taskdb", bus=bus)
                episodes.append(episode)
                try:
                    publisher = EpisodePublisher(episode, bus, observations=True)
                    running = True
                    while running:
                        running = episode.step()
                        publisher.publish(force=not running)
                    publisher.close()
                    return episode.result()
                finally:
                    episode.close()
        finally:
            recorder.close()
    finally:
        bus.close()
