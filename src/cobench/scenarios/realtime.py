"""A real-time episode: one scenario episode paced to the wall clock, published on the bus.

``RealTimeEpisode`` (what ``cobench demo`` plays) runs an
:class:`~cobench.scenarios.episode.Episode` in a thread, paced to the wall clock (``speed``
times real time), and publishes what the UI shows
(:class:`~cobench.runtime.recording.publisher.EpisodePublisher`, shared with a recorded
``cobench run``):

- ``/workbench/state`` (25 Hz, lossy): time, blocks, arms (link origins, TCP, moving), hand;
- ``/social_force/human`` (25 Hz, lossy): the hand's ellipse (``Ellipse.to_dict()``);
- ``/social_force/robot`` (25 Hz, lossy): each arm's own ellipse, its TCP's motion read as a
  hand (``{"t", "arms": {arm: Ellipse.to_dict() or None}}``);
- ``/hand/position`` (30 Hz, lossy): the hand samples the robot receives (PointStamped);
- ``/planner/decision`` (each decision, lossy): ``Decision.to_dict()``;
- ``/intent/human`` (peer and student mode, each new belief, about every 50 ms of simulated
  time, lossy): the robot's belief about which role the person heads for, or whose next step
  the instructor points at (``belief_message``). Under the intent policy it is the belief the
  planner is told; under any other a monitor forms the same belief from the same perceptions
  without telling the planner anything;
- ``/scenario/events`` (each event, reliable): the episode's events;
- ``/kinect/points`` (1 Hz, lossy): the virtual Kinect's cloud, downsampled, from above
  (rendered on the loop's thread: about 50 ms a frame, so the loop catches up after it).

It listens on ``/hand/command`` (PointStamped) when the human is ``remote``: the browser's
drag moves the hand. The task tree manager serves ``/task_tree/adjust`` on the same bus,
and publishes ``/task_tree/state`` and ``/task_tree/events`` itself.

It owns the arms, so it owns their emergency stop (docs/safety.md,
:mod:`cobench.runtime.executive.emergency`): ``/emergency_stop`` engages it,
``/emergency_stop/release`` releases it by a person's name, ``/emergency_stop/state`` says
where it is, and :meth:`RealTimeEpisode.engage` / :meth:`RealTimeEpisode.release` do the same
from this process (``cobench demo`` engages it on ``SIGUSR1``). The executive's heartbeat
(``/executive/heartbeat``, 10 Hz) goes out after its ticks while the episode plays, for any
other owner of arms to watch; the demo does not watch its own: its executive and its arms are
stepped by the same loop, so an executive that stalls stalls the arms with it, and a stall
(a kernel compiled on first use, a loaded machine) must not stop the demo by itself.

Publishing never waits for a subscriber: the bus callbacks of the web gateway only enqueue.
With ``record``, every topic also goes to an MCAP file (``McapRecorder``; the visual streams
may be dropped from if the writer falls behind, nothing else is), and each decision comes with
its ``/planner/observation`` for ``cobench replay``. Once the episode has ended its final state
(and its last belief) is published again every 0.2 s, for pages that join late.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cobench.planning import Mode
from cobench.planning.intent import IntentBelief
from cobench.robot.estop import EStopLatch, EStopTransition
from cobench.runtime.bus import Bus, Subscription
from cobench.runtime.clock import stamp_seconds
from cobench.runtime.codec import MessageError, decode
from cobench.runtime.executive.emergency import EmergencyStopNode, HeartbeatPublisher
from cobench.runtime.nodes.messages import HAND_TOPIC
from cobench.runtime.pacing import Pacer
from cobench.runtime.recording import McapRecorder
from cobench.runtime.recording.publisher import (
    KINECT_PERIOD,
    KINECT_POINTS,
    STATE_PERIOD,
    EpisodePublisher,
    publish_belief,
)
from cobench.runtime.recording.topics import (
    DECISION_TOPIC,
    EPISODE_TOPICS,
    EVENTS_TOPIC,
    FORCE_TOPIC,
    HAND_COMMAND_TOPIC,
    INTENT_TOPIC,
    KINECT_TOPIC,
    OBSERVATION_TOPIC,
    WORKBENCH_TOPIC,
    is_lossy,
)
from cobench.scenarios.config import (
    MODE_SCENARIOS,
    SCENARIOS,
    Policy,
    ScenarioConfig,
    ScenarioResult,
)
from cobench.scenarios.episode import Episode
from cobench.scenarios.intent import IntentInput
from cobench.scenarios.robot import ROBOT, TASK
from cobench.scenarios.tablet_mode import TabletMode
from cobench.scene import layout

__all__ = [
    "DECISION_TOPIC",
    "EVENTS_TOPIC",
    "FORCE_TOPIC",
    "HAND_COMMAND_TOPIC",
    "HAND_TOPIC",
    "INTENT_TOPIC",
    "KINECT_PERIOD",
    "KINECT_POINTS",
    "KINECT_TOPIC",
    "OBSERVATION_TOPIC",
    "STATE_PERIOD",
    "WORKBENCH_TOPIC",
    "RealTimeEpisode",
    "RealTimeOptions",
    "demo_database",
    "layout_message",
]

log = logging.getLogger(__name__)

INFERRED_MODES = frozenset({Mode.PEER, Mode.STUDENT})
"""The modes whose robot infers the person's goal (``cobench.scenarios.intent``)."""


@dataclass(frozen=True, slots=True)
class RealTimeOptions:
    """What the real-time episode plays.

    Attributes:
        mode: the robot's mode (student, peer, instructor).
        scenario: fig4, fig5 or fig6 (default: the mode's).
        human: ``scripted`` (the scenario's human) or ``remote`` (the browser drives the hand).
        seed: the episode's seed.
        speed: simulated seconds per wall second.
        max_time: simulated seconds the episode may last.
        kinect: publish the virtual Kinect's cloud.
        policy: the robot's policy (``social``, the paper's planner, by default; ``roles``:
            its mode follows the person, and the tablet may set it).
    """

    mode: str = "peer"
    scenario: str | None = None
    human: str = "scripted"
    seed: int = 0
    speed: float = 1.0
    max_time: float = 600.0
    kinect: bool = True
    policy: str = Policy.SOCIAL.value

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "policy", Policy(self.policy).value)
        except ValueError:
            raise ValueError(
                f"policy must be one of {[p.value for p in Policy]}, got {self.policy!r}"
            ) from None
        try:
            mode = Mode(self.mode)
        except ValueError:
            raise ValueError(
                f"mode must be one of {[m.value for m in Mode]}, got {self.mode!r}"
            ) from None
        scenario = self.scenario or MODE_SCENARIOS[mode]
        if scenario not in SCENARIOS:
            raise ValueError(f"scenario must be one of {list(SCENARIOS)}, got {scenario!r}")
        if SCENARIOS[scenario] is not mode:
            raise ValueError(
                f"scenario {scenario} is the {SCENARIOS[scenario].value} mode's; "
                f"for --mode {mode.value} use {MODE_SCENARIOS[mode]}"
            )
        object.__setattr__(self, "scenario", scenario)
        ScenarioConfig(scenario, policy=Policy(self.policy))  # a policy the mode has
        if self.human not in ("scripted", "remote"):
            raise ValueError(f"human must be 'scripted' or 'remote', got {self.human!r}")
        if not (isinstance(self.speed, int | float) and 0 < self.speed <= 20):
            raise ValueError(f"speed must be in (0, 20] times real time, got {self.speed!r}")


def layout_message() -> dict[str, Any]:
    """The workbench's fixed geometry, for the pages to draw (m, world frame)."""
    return {
        "table": list(layout.TABLE_SIZE),
        "arms": {arm: list(layout.arm_base(arm)) for arm in layout.ARM_NAMES},
        "blocks": {
            spec.name: {"half_size": list(spec.half_size), "rgba": list(spec.rgba)}
            for spec in layout.BLOCKS
        },
        "hand_radius": layout.HAND_RADIUS,
        "hand_bounds": [list(bound) for bound in layout.HAND_BOUNDS],
    }


class RealTimeEpisode:
    """Steps an episode in real time on ``bus`` and publishes it (see the module doc).

    ``record``: an MCAP file to record every topic of the episode to, in simulated time
    (``RecordingError`` at once if it cannot be written); the decisions then come with their
    ``/planner/observation``, for ``cobench replay``.
    """

    def __init__(
        self,
        options: RealTimeOptions,
        bus: Bus,
        database: Path,
        record: Path | None = None,
        *,
        gate: threading.Event | None = None,
        on_result: Callable[[ScenarioResult], object] | None = None,
    ) -> None:
        self.options = options
        self.bus = bus
        self.gate = gate
        """Set when the episode may start (a participant's consent); ``None``: at once."""
        self.on_result = on_result
        """Called with the episode's result once it has ended (not if it never started)."""
        assert options.scenario is not None
        config = ScenarioConfig(
            options.scenario,
            seed=options.seed,
            policy=Policy(options.policy),
            max_time=options.max_time,
        )
        self.recorder: McapRecorder | None = None
        if record is not None:  # before the episode, so the manager's first state is kept
            self.recorder = self._recorder(record, config)
        self.estop = EStopLatch()
        """The emergency stop the episode's arms obey."""
        try:
            self.episode = Episode(config, database, bus=bus, human=options.human, estop=self.estop)
        except BaseException:
            if self.recorder is not None:
                self.recorder.close()
            raise
        self.publisher = EpisodePublisher(
            self.episode,
            bus,
            human=options.human,
            kinect=options.kinect,
            observations=record is not None,
        )
        self.intent: IntentInput | None = self._intent_input()
        """Peer and student mode: where the belief on ``/intent/human`` comes from (the
        robot's own input under the intent policy, else a monitor); ``None``: no belief is
        published."""
        self._published: IntentBelief | None = None
        self.tablet_mode = TabletMode(self.episode, bus)
        """The tablet's requests for the robot's mode, and the mode on ``/robot/mode``."""
        self.estop_node = EmergencyStopNode(bus, self.estop, owner="demo", watch_heartbeat=False)
        self.heartbeat = HeartbeatPublisher(bus)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._subscriptions: list[Subscription] = []
        self.error: BaseException | None = None
        """What stopped the loop, if it failed."""

    def _recorder(self, path: Path, config: ScenarioConfig) -> McapRecorder:
        topics = [*EPISODE_TOPICS, HAND_COMMAND_TOPIC]
        if Mode(self.options.mode) in INFERRED_MODES:
            topics.append(INTENT_TOPIC)
        if self.options.kinect:
            topics.append(KINECT_TOPIC)

        def clock() -> float:  # simulated time; 0 while the episode is being built
            episode = self.__dict__.get("episode")
            return 0.0 if episode is None else float(episode.bench.time)

        return McapRecorder(
            path,
            self.bus,
            topics,
            clock=clock,
            lossy=[topic for topic in topics if is_lossy(topic)],
            metadata={"scenario": config.scenario, "seed": str(config.seed), "time": "simulated"},
        )

    # -- lifecycle ----------------------------------------------------------------------

    def start(self) -> RealTimeEpisode:
        """Start stepping (in a thread) and listening for hand commands and the stop."""
        self.estop_node.start()
        self.tablet_mode.start()
        if self.options.human == "remote":
            self._subscriptions.append(self.bus.subscribe(HAND_COMMAND_TOPIC, self._on_hand))
        self._thread = threading.Thread(target=self._loop, name="cobench-realtime", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop stepping, stop listening, free the episode, finish the recording."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
            self._thread = None
        self.estop_node.close()
        self.tablet_mode.close()
        for subscription in self._subscriptions:
            subscription.close()
        self._subscriptions = []
        self.publisher.close()
        try:
            self.episode.close()
        finally:
            if self.recorder is not None:
                summary = self.recorder.close()
                log.info("recorded %d messages in %s", summary.messages, summary.path)

    def __enter__(self) -> RealTimeEpisode:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- input --------------------------------------------------------------------------

    def engage(self, source: str) -> EStopTransition:
        """Engage the emergency stop from ``source`` (``signal``, ``key``, ...): the arms stop
        at the next physics step."""
        return self.estop_node.engage(source)

    def release(self, by: str) -> EStopTransition:
        """Release the emergency stop by the person ``by``; ``ValueError`` without one."""
        return self.estop_node.release(by)

    def _on_hand(self, payload: bytes) -> None:
        try:
            message = decode(payload)
            point = message["point"]
            xyz = [float(point["x"]), float(point["y"]), float(point["z"])]
            self.episode.command_hand(xyz if xyz[2] > 0.02 else xyz[:2])
        except (MessageError, KeyError, TypeError, ValueError) as error:
            log.warning("ignored a hand command: %s", error)

    # -- the loop -----------------------------------------------------------------------

    def _loop(self) -> None:
        """The episode's loop (:meth:`Episode.run`) paced to the wall clock; once it has
        ended, its final state is published again every 0.2 s for pages that join late."""
        try:
            while self.gate is not None and not self.gate.is_set():
                self.publisher.publish(force=True)  # the pages show the table, waiting
                if self._stop.wait(0.2):
                    return
            result = self.episode.run(
                stop=self._stop,
                after_step=self._after_step,
                pace=Pacer(self.options.speed, self._stop).wait_for,
            )
            if self.on_result is not None:
                self.on_result(result)
            while not self._stop.is_set():
                self.publisher.publish(force=True)
                self._publish_belief(again=True)
                self.tablet_mode.publish(again=True)
                self._stop.wait(0.2)
        except BaseException as error:  # report it; the web page shows the last state
            log.exception("the real-time episode stopped")
            self.error = error

    def _after_step(self, going: bool) -> None:
        self.publisher.publish()
        episode = self.episode
        if going and episode.bench.time >= episode.spec.robot_start:
            self.heartbeat.beat()  # after the robot's ticks: its first, slow one, is behind
        self._update_belief()
        self._publish_belief()
        self.tablet_mode.apply()

    # -- the intent belief ----------------------------------------------------------------

    def _intent_input(self) -> IntentInput | None:
        """The source of the published belief: the episode's own input under the intent
        policy (the belief the planner is told), else a monitor of its own; None in
        instructor mode (the robot leads: there is no goal of the person's to infer)."""
        episode = self.episode
        if episode.config.mode not in INFERRED_MODES:
            return None
        if isinstance(episode.robot_input, IntentInput):
            return episode.robot_input
        return IntentInput(episode)

    def _update_belief(self) -> None:
        """Step the monitor, if the belief is one: from the time the robot starts, as the
        intent policy's input is. It reads only what the robot perceives (the hand samples,
        the force field, the task tree, where the skills work) and writes only itself, so the
        episode plays the same with it or without it."""
        intent, episode = self.intent, self.episode
        if intent is None or intent is episode.robot_input:
            return  # none, or stepped by the episode itself
        t = stamp_seconds(episode.bench.time)  # the time the episode's own input is given
        if t >= episode.spec.robot_start:
            intent(t)

    def _publish_belief(self, *, again: bool = False) -> None:
        """Publish the newest belief once it is formed (``again``: the last one, again)."""
        intent = self.intent
        if intent is None or not intent.beliefs:
            return
        at, belief = intent.beliefs[-1]
        if belief is not self._published or again:
            self._published = belief
            publish_belief(self.bus, at, ROBOT, belief)

    def workbench_state(self) -> dict[str, Any]:
        """What the live workbench page draws, now."""
        return self.publisher.workbench_state()

    def kinect_cloud(self) -> dict[str, Any]:
        """The virtual Kinect's cloud, a fixed random subset of ``KINECT_POINTS`` points."""
        return self.publisher.kinect_cloud()


def demo_database() -> Path:
    """The demo's task tree database, in the per-user data directory."""
    from cobench.paths import data_dir

    folder = data_dir() / "demo"
    folder.mkdir(parents=True, exist_ok=True)
    return folder / f"{TASK}.taskdb"
