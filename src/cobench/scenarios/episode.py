"""One scenario episode on the simulated workbench: :func:`run_scenario`.

Everything runs in this process and in simulated time, so an episode is deterministic: the
workbench (MuJoCo), the task tree manager (its SQLite file in a temporary folder) on an
in-process bus with a client for each agent, the simulated person, the human's social force
estimated from the hand samples (below), and the robot's cooperative executive deciding at
20 Hz and controlling both arms at 100 Hz.

The robot's hand samples come from a :mod:`~cobench.scenarios.hand_sensing` sensor, as the
config's ``hand`` says: the hand tracker on the virtual Kinect's rendered point clouds (its
real misses, errors and latency), or the fast stand-in whose error, latency and misses are
fitted from the tracker's measurements.

The arms obey the episode's emergency stop (:attr:`Episode.estop`) before anything else: at
the first physics step after it engages every arm is stopped, and until a person releases
it every arm keeps that hold whatever it is commanded (by this process's executive or by one
in another process), while the executive is told (``Senses.emergency_stop``) and decides
nothing. An episode whose stop never engages is the same as without one.
"""

from __future__ import annotations

import copy
import math
import tempfile
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cobench.robot.estop import ArmHold, EStopLatch, HoldChange
from cobench.runtime.bus import Bus, InProcessBus
from cobench.runtime.clock import stamp_seconds
from cobench.runtime.executive import (
    ArmReading,
    ExecutiveView,
    Senses,
    SkillReinforcer,
    keyframe_positions,
)
from cobench.runtime.identity import ServerVerifier
from cobench.runtime.tasktree.client import TaskTreeClient
from cobench.runtime.tasktree.manager import TaskTreeManager
from cobench.runtime.tasktree.patient import PatientTaskTree
from cobench.runtime.tasktree.store import TaskStore
from cobench.scenarios.baselines import robot_input
from cobench.scenarios.config import (
    CONFLICT_DISTANCE,
    EpisodeMetrics,
    Policy,
    ScenarioConfig,
    ScenarioResult,
    Variation,
)
from cobench.scenarios.fluency import Activity, Fluency, TimelineRecorder, fluency
from cobench.scenarios.hand_body import HandBody
from cobench.scenarios.hand_sensing import HandSensor, hand_sensor
from cobench.scenarios.people import (
    HUMAN,
    HandMotion,
    HandTo,
    Human,
    HumanError,
    MotorTraits,
    TabletOp,
    TabletRequest,
)
from cobench.scenarios.people.actions import checked_request
from cobench.scenarios.people.remote import RemotePerson
from cobench.scenarios.registry import scenario
from cobench.scenarios.robot import (
    ROBOT,
    TASK,
    lesson_order,
    planner_mode,
    plans_of,
    robot_executive,
    social_force_params,
)
from cobench.scenarios.role_monitor import RoleMonitor
from cobench.scenarios.sight import PersonSight
from cobench.scene import layout
from cobench.sim.separation import ProximitySensor
from cobench.sim.skill_world import BenchWorld
from cobench.sim.workbench import Workbench
from cobench.skills.library import SkillLibrary
from cobench.socialforce import SocialForceField
from cobench.tasks import TaskTreeError, load_task_definition

TICK = 0.01
"""Control period (s)."""

INTRUSION_RADIUS = 0.08
"""The hand within this distance (m, table plane) of a keyframe of the skill the robot is
executing is inside that skill's region."""

INTRUSION_MEMORY = 1.0
"""Seconds after the robot stops executing a skill during which its region still counts."""

PERCEPTION_PERIOD = 0.05
"""A simulated person takes in the scene and acts this often (s)."""

MOVED_RECENTLY = 0.3
"""A hand put somewhere directly (a person at the browser) counts as active this long (s)
after it moved."""

ROBOT_ACTIVE_WORK = ("task", "demo", "approach")
"""What an arm does that counts as the robot being active on the activity timeline (going
back to rest after yielding or after a lesson is not)."""

RobotFactory = Callable[["Episode"], ExecutiveView]
"""Builds an episode's robot from the episode (its bench, bus and plans): a remote one, in
a distributed run."""


def motor_traits(variation: Variation) -> MotorTraits:
    """How a person with ``variation`` moves and reacts: peak hand speed 0.5 m/s times its
    speed factor, its reaction time, aim noise and hesitation."""
    return MotorTraits(
        peak_speed=0.5 * variation.speed,
        reaction=variation.reaction,
        aim_noise=variation.gesture_noise,
        hesitation=variation.hesitation,
    )


class Episode:
    """The parts of one episode and its loop: :meth:`step` is one tick, calling the
    scenario's hooks (``cobench.scenarios.hooks``) in their fixed order; :meth:`run` is the
    loop every kind of run plays (``run_scenario`` at once, the demo paced to the wall clock,
    the distributed simulator node publishing the clock). Args:
        config: what to play.
        database: the task tree manager's SQLite file (an existing one is replaced).
        bus: the bus the manager serves on and the agents talk over (a fresh in-process
            bus by default; the demo shares its bus with the web gateway).
        human: ``"scripted"`` (the scenario's simulated person, who sees only what a person
            at the table sees), ``"remote"`` (the hand goes where :meth:`command_hand` says: a
            person at the browser), or any :class:`~cobench.scenarios.people.Human`.
        robot: builds the robot agent instead of the in-process executive (a distributed
            run's proxy of ``cobench node executive``); ``None``: the executive runs here.
        request_ids: the ids of the agents' task tree requests when the manager is another
            process (random by default; a resumable simulator's come from its journal).
        manager: the public key of that manager: only its signed answers are taken.
        estop: the emergency stop the arms obey (a fresh, released one by default; a
            real-time run's is engaged from the bus, the pages and signals).

    With ``database=None`` the episode starts no task tree manager: one must serve on
    ``bus`` already (``cobench node taskmanager``), with a fresh tree.
    """

    def __init__(
        self,
        config: ScenarioConfig,
        database: Path | None,
        *,
        bus: Bus | None = None,
        human: str | Human = "scripted",
        robot: RobotFactory | None = None,
        request_ids: Callable[[], str] | None = None,
        manager: ServerVerifier | None = None,
        estop: EStopLatch | None = None,
    ) -> None:
        self.estop = EStopLatch() if estop is None else estop
        """The emergency stop the arms obey (see the module doc)."""
        if not isinstance(human, Human) and human not in ("scripted", "remote"):
            raise ValueError(
                f"human must be 'scripted', 'remote' or a Human (an object with a name and "
                f"act(view)), got {human!r}"
            )
        if database is None and bus is None:
            raise ValueError("an episode without its own manager (database=None) needs a bus")
        try:
            self._build(config, database, bus, human, robot, request_ids, manager)
        except BaseException:
            self.close()  # nothing half-built outlives a failed start
            raise

    def _build(
        self,
        config: ScenarioConfig,
        database: Path | None,
        bus: Bus | None,
        human: str | Human,
        robot: RobotFactory | None,
        request_ids: Callable[[], str] | None,
        manager: ServerVerifier | None,
    ) -> None:
        self.config = config
        self.spec = scenario(config.scenario)
        self.hooks = self.spec.load_hooks()
        seed = config.seed
        self.bench = bench = Workbench(seed=seed)
        for block, dx, dy in config.variation.block_shifts:
            bench.move_block(block, bench.block_position(block)[:2] + np.array([dx, dy]))
        bench.step(0.05)
        self.hold = ArmHold(self.estop, {arm: bench.arm(arm) for arm in layout.ARM_NAMES})
        """The arms obeying :attr:`estop`, applied before every physics step."""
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
        self.robot_tree: TaskTreeClient | PatientTaskTree = TaskTreeClient(
            self.bus, manager=manager
        )
        self.human_tree: TaskTreeClient | PatientTaskTree = TaskTreeClient(
            self.bus, manager=manager
        )
        if self.manager is None:  # a manager in another process may restart: ask again
            self.robot_tree = PatientTaskTree(self.robot_tree, request_ids=request_ids)
            self.human_tree = PatientTaskTree(self.human_tree, request_ids=request_ids)
        self.plans = plans = plans_of(self.snapshot())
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
        self.person_rng = np.random.default_rng([seed, 1])
        """The simulated person's own generator (their intent, their reactions, their hand)."""
        self.hand_sensor: HandSensor = hand_sensor(
            config.hand, bench, np.random.default_rng([seed, 2])
        )
        """Where the robot's hand samples come from (the tracker, or its fitted model)."""

        def regions(node: str) -> np.ndarray:
            return keyframe_positions(plans[node], world, layout.arm_base_pose)

        self.regions = regions
        self.human: Human
        if isinstance(human, Human):
            self.human = human
        elif human == "remote":
            self.human = RemotePerson()
        else:
            self.human = self.hooks.initialize_episode(self)
        self.robot_input = robot_input(self)
        """What the robot's planner reads or is told each tick, as the policy says."""
        self.role_monitor = (
            RoleMonitor(self, planner_mode(config)) if config.policy is Policy.ROLES else None
        )
        """Under the roles policy, what infers the person's role and switches the robot's
        mode; else ``None``."""
        self.sight = PersonSight(bench)
        self.body = HandBody(bench, self.human.name, self.person_rng)
        self._next_look = 0.0
        self._hand_label: str | None = None
        self._moved_at = -math.inf
        self.timeline = TimelineRecorder()
        """Who was active when (the person's hand motions, each arm's work): the fluency
        metrics' input."""
        self._lanes: dict[str, tuple[str, str] | None] = {}
        self.stop_reason: str | None = None
        """Why the episode stopped early (a person's malformed command), if it did."""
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
        self._delivered_at = -math.inf
        self._last_hand: np.ndarray | None = None
        self._hand_speed = 0.0
        self.completed_at: float | None = None
        self._next_check = 0.0
        self.on_sample: Callable[[str, float, np.ndarray], None] | None = None
        """Called with every hand sample the social force field gets (agent, t, position):
        a recorder keeps them, so each decision's force can be rebuilt."""
        self.on_robot_events: Callable[[list[dict[str, Any]]], object] | None = None
        """Called with the events of every robot tick (a skill reinforcer counts the
        confirmed executions among them)."""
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
        for part, action in (
            ("hand_sensor", "close"),
            ("manager", "stop"),
            ("store", "close"),
            ("bench", "close"),
        ):
            thing = self.__dict__.get(part)
            if thing is not None:
                getattr(thing, action)()
        if self.__dict__.get("_owns_bus"):
            self.bus.close()

    def command_hand(self, position: Sequence[float]) -> None:
        """Where a remote human's hand should be (x, y, or x, y, z; m): applied at the next
        tick. ``ValueError`` if the episode's human is scripted or the point is outside the
        hand's reach."""
        if not isinstance(self.human, RemotePerson):
            raise ValueError("this episode's human is scripted; start it with human='remote'")
        self.human.command(position)

    def tell_mode(self, mode: str | None) -> None:
        """The tablet's choice of the robot's mode (``student``, ``peer``, ``instructor``),
        held until ``None`` hands it back to inference, carried out at once. ``ValueError``
        (nothing changed) unless the episode runs the roles policy, or on an unknown mode."""
        monitor = self.role_monitor
        if monitor is None:
            raise ValueError(
                f"the robot's mode is fixed under the {self.config.policy.value} policy; "
                "only the roles policy takes a mode from the tablet"
            )
        monitor.tell(stamp_seconds(self.bench.time), mode)

    @property
    def traits(self) -> MotorTraits:
        """How the episode's person moves and reacts (from the config's variation)."""
        return motor_traits(self.config.variation)

    def let_person_act(self, t: float) -> None:
        """Every ``PERCEPTION_PERIOD``: show the person their view (the world and the
        tablet only) and carry out what they do; every tick: move their hand on. A malformed
        command raises ``HumanError`` before anything of it is done."""
        if t + 1e-9 >= self._next_look:
            self._next_look = t + PERCEPTION_PERIOD
            view = self.sight.view(t, self.human_tree.snapshot(), hand_busy=self.body.busy)
            actions = self.human.act(view)
            if actions.hand is not None:
                before = self.bench.hand_position().copy()
                self.body.command(actions.hand)
                if isinstance(actions.hand, HandMotion):
                    self._hand_label = actions.hand.label or "motion"
                elif isinstance(actions.hand, HandTo) and (
                    float(np.linalg.norm(self.bench.hand_position() - before)) > 1e-3
                ):
                    self._moved_at = t
            for request in actions.tablet:
                self._tap(t, checked_request(self.human.name, request))
            for report in actions.reports:
                self._log_report(t, report)
        self.body.update()

    def _tap(self, t: float, request: TabletRequest) -> None:
        try:
            getattr(self.human_tree, request.op.value)(request.node, HUMAN)
        except TaskTreeError as refused:
            self._human_event(t, "refused", request.node, op=request.op.value, error=str(refused))
            return
        if request.op in (TabletOp.CLAIM, TabletOp.RELEASE):
            self._human_event(t, request.op.value, request.node)

    def _log_report(self, t: float, report: Mapping[str, Any]) -> None:
        kind = report.get("type") if isinstance(report, Mapping) else None
        if not isinstance(kind, str):
            raise HumanError(
                f"human {self.human.name!r}: a report is a mapping with a 'type', got {report!r}"
            )
        extra = {k: v for k, v in report.items() if k not in ("type", "node", "t", "agent")}
        self._human_event(t, kind, report.get("node"), **extra)

    def _human_event(self, t: float, kind: str, node: Any, **extra: Any) -> None:
        self.events.append({"t": round(t, 4), "agent": HUMAN, "type": kind, "node": node, **extra})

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
        return (
            self.completed_at is not None
            or self.stop_reason is not None
            or self.bench.time >= self.config.max_time
        )

    def run(
        self,
        *,
        stop: threading.Event | None = None,
        after_step: Callable[[bool], None] | None = None,
        pace: Callable[[float], None] | None = None,
    ) -> ScenarioResult:
        """Play to the end (or until ``stop`` is set) and return the result.

        The one loop of every kind of run; they differ only in their clock and pacing. An
        embedded run passes nothing; a recorded or live one publishes in ``after_step``
        (called after every tick with whether the episode goes on); a live one sleeps in
        ``pace`` (called with the simulated time, e.g. ``Pacer.wait_for``); a distributed
        one publishes the clock and the hand from :attr:`on_tick` and :attr:`on_sample`.
        """
        running = True
        while running and not (stop is not None and stop.is_set()):
            running = self.step()
            if after_step is not None:
                after_step(running)
            if pace is not None and running:
                pace(self.bench.time)
        return self.result()

    def step(self) -> bool:
        """One control tick (10 ms of simulated time); False once the episode has ended."""
        if self.finished:
            return False
        bench = self.bench
        for change in self.hold.apply():
            self._stop_event(change)
        bench.step(TICK)
        t = stamp_seconds(bench.time)  # as every node on a bus sees it (runtime.clock)
        if self.on_tick is not None:
            self.on_tick(t)
        try:
            self.hooks.before_step(self, t)
        except HumanError as error:
            self.stop_reason = str(error)
            self._human_event(t, "stopped", None, reason=self.stop_reason)
            return False
        self._sample_hand(t)
        readings = self._measure(t)
        if t >= self.spec.robot_start:
            force, told = self.robot_input(t)
            senses = Senses(
                t,
                force,
                hand_age=t - self._last_sample,
                hand_speed=self._hand_speed,
                arms=readings,
                told=told,
                emergency_stop=self.hold.holding,
            )
            ticked = self.robot.tick(senses)
            if self.on_robot_events is not None and ticked:
                self.on_robot_events(ticked)
            for event in ticked:
                self.events.append(event)
                if event["type"] == "protective_stop":
                    self.protective_stops += 1
            if self.role_monitor is not None:
                self.role_monitor(t)
        self._intrusions(t)
        if not self._robot_working():
            self.idle_time += TICK
        self._record_activity(t)
        self.hooks.after_step(self, t)
        if t >= self._next_check:
            self._next_check = t + 0.1
            if self.hooks.should_terminate(self, self.snapshot()):
                self.completed_at = t
                self.events.append(
                    {
                        "t": round(t, 4),
                        "agent": "task_tree",
                        "type": "complete",
                        "node": self.hooks.goal_node(self),
                    }
                )
                return False
        return not self.finished

    def _stop_event(self, change: HoldChange) -> None:
        """An ``estop`` event: the arms ``stopped`` (what engaged the stop, which arms took
        it, which raised) or ``released`` (by whom), at the time the physics step starts."""
        extra: dict[str, Any]
        if change.report is not None:
            extra = {"source": change.source, "arms": list(change.report.stopped)}
            if change.report.failed:
                extra["failed"] = dict(change.report.failed)
        else:
            extra = {"by": change.by}
        t = stamp_seconds(self.bench.time)
        self.events.append(
            {"t": round(t, 4), "agent": "estop", "type": change.kind, "node": None, **extra}
        )

    def _sample_hand(self, t: float) -> None:
        """Take the hand samples the sensor delivers at ``t`` (stamped when the camera saw
        the hand), unless a configured dropout swallows them."""
        samples = self.hand_sensor.poll(t)
        dropout = self.config.hand_dropout
        if dropout is not None and dropout[0] <= t < dropout[0] + dropout[1]:
            return
        for sample in samples:
            stamp, hand = sample.stamp, np.asarray(sample.position)
            if stamp <= self._last_sample:
                continue
            if self._last_hand is not None and math.isfinite(self._last_sample):
                self._hand_speed = float(
                    np.linalg.norm(hand - self._last_hand) / (stamp - self._last_sample)
                )
            self._last_hand = hand
            self._last_sample = stamp
            self._delivered_at = t
            self.field.add(HUMAN, stamp, hand[:2])
            if self.role_monitor is not None:
                self.role_monitor.sample(stamp, hand)
            if self.on_sample is not None:
                self.on_sample(HUMAN, stamp, hand[:2])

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

    def _record_activity(self, t: float) -> None:
        """Tell the timeline who is active now: the person while their hand carries out a
        motion (or just moved, when placed directly), each arm while it works."""
        lanes: dict[str, tuple[str, str] | None] = {}
        if self.body.busy:
            lanes[HUMAN] = (HUMAN, self._hand_label or "motion")
        elif t - self._moved_at <= MOVED_RECENTLY:
            lanes[HUMAN] = (HUMAN, "hand moved")
        else:
            lanes[HUMAN] = None
        for arm in layout.ARM_NAMES:
            job = self.robot.job(arm)
            working = job is not None and job[0].value in ROBOT_ACTIVE_WORK
            lanes[arm] = (ROBOT, f"{job[0].value} {job[1]}") if working else None  # type: ignore[index]
        if lanes != self._lanes:
            self._lanes = lanes
            self.timeline.update(t, lanes)

    def activities(self) -> tuple[Activity, ...]:
        """The activity timeline so far (the whole episode's once :attr:`finished`)."""
        return copy.deepcopy(self.timeline).close(stamp_seconds(self.bench.time))

    def _intrusions(self, t: float) -> None:
        """An ``intrusion`` event when the hand (as last sampled) enters the region of a skill
        node the robot executes, or executed less than ``INTRUSION_MEMORY`` ago (so a hand
        arriving just after the robot yielded still counts)."""
        for arm in layout.ARM_NAMES:
            job = self.robot.job(arm)
            if job is not None and job[0].value in ("task", "demo") and job[1] is not None:
                self._recent[job[1]] = t
        if self._last_hand is None or self._delivered_at != t:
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

    def snapshot(self) -> dict[str, Any]:
        """The task tree now: the manager's own, or the remote manager's."""
        if self.manager is not None:
            return self.manager.snapshot()
        return self.robot_tree.snapshot()

    def result(self) -> ScenarioResult:
        """What happened so far (the whole episode once :attr:`finished`)."""
        events = sorted(self.events, key=lambda e: e["t"])
        completed = self.completed_at is not None
        activities = self.activities()
        horizon = self.completed_at if self.completed_at is not None else self.bench.time
        team = fluency(activities, horizon) if horizon > 0 else None
        metrics = EpisodeMetrics(
            completed=completed,
            completion_time=self.completed_at,
            conflicts=self.conflicts,
            aborts=sum(1 for e in events if e["type"] == "abort"),
            protective_stops=self.protective_stops,
            idle_time=round(self.idle_time, 4),
            min_separation=self.min_separation,
            **self.hooks.metrics(self, events),
            skills_run=sum(
                1 for e in events if e["type"] in ("skill_start", "stage") and e["agent"] == ROBOT
            ),
            **({} if team is None else team_metrics(team)),
        )
        learned = self.hooks.learned_order(self)
        return ScenarioResult(
            config=self.config,
            completed=completed,
            sim_time=round(self.bench.time, 4),
            min_separation=self.min_separation,
            events=events,
            metrics=metrics,
            learned_order=learned,
            stop_reason=self.stop_reason,
            timeline=activities,
            person=self.hooks.person(self),
            intent=self.hooks.intent(self),
            roles=self.hooks.roles(self),
        )


def team_metrics(team: Fluency) -> dict[str, Any]:
    """The fluency metrics as :class:`EpisodeMetrics` fields."""
    return {
        "human_idle": round(team.human_idle, 3),
        "robot_idle": round(team.robot_idle, 3),
        "concurrent": round(team.concurrent, 3),
        "functional_delay": (
            None if team.functional_delay is None else round(team.functional_delay, 4)
        ),
        "functional_delay_share": round(team.functional_delay_share, 3),
    }


def run_scenario(
    config: ScenarioConfig,
    *,
    record: str | Path | None = None,
    reinforce: str | Path | None = None,
    robot: RobotFactory | None = None,
) -> ScenarioResult:
    """Play one episode and return its result (deterministic for a given config).

    ``robot`` builds the robot instead of the in-process executive on the simulated arms
    (``cobench.scenarios.ros_arms.ros_arms_robot``: the same executive, its arms over ROS).

    With ``reinforce`` (a skill library folder), every execution whose goal the world
    confirmed is counted into that library's skill graphs (``cobench skill show`` shows the
    counts); the episode itself plays the shipped skills, so its result is the same.

    With ``record`` (an ``.mcap`` path), the episode also publishes its topics on its bus
    (hand, workbench state, social force, decisions with their observations, scenario and
    task tree events) and they are recorded there, in simulated time; the result is the same.
    A bad path raises ``RecordingError`` before the episode starts.
    """
    if record is not None:
        if reinforce is not None or robot is not None:
            raise ValueError("a recorded run takes neither reinforce nor robot")
        return _run_recorded(config, record)
    with tempfile.TemporaryDirectory(prefix="cobench-episode-") as folder:
        episode = Episode(config, Path(folder) / f"{TASK}.taskdb", robot=robot)
        try:
            if reinforce is not None:
                reinforcer = SkillReinforcer(SkillLibrary(reinforce), episode.plans)
                episode.on_robot_events = reinforcer.observe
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
                    result = episode.run(
                        after_step=lambda going: publisher.publish(force=not going)
                    )
                    publisher.close()
                    return result
                finally:
                    episode.close()
        finally:
            recorder.close()
    finally:
        bus.close()
