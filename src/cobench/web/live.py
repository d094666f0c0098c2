"""The live demo: one scenario episode stepped in real time, published on the bus.

``LiveDemo`` runs an :class:`~cobench.experiments.scenarios.runner.Episode` in a thread,
paced to the wall clock (``speed`` times real time), and publishes what the UI shows:

- ``/workbench/state`` (25 Hz, lossy): time, blocks, arms (link origins, TCP, moving), hand;
- ``/social_force/human`` (25 Hz, lossy): the hand's ellipse (``Ellipse.to_dict()``);
- ``/hand/position`` (30 Hz, lossy): the hand samples the robot receives (PointStamped);
- ``/planner/decision`` (each decision, lossy): ``Decision.to_dict()``;
- ``/scenario/events`` (each event, reliable): the episode's events;
- ``/kinect/points`` (1 Hz, lossy): the virtual Kinect's cloud, downsampled, from above
  (rendered on the loop's thread: about 50 ms a frame, so the loop catches up after it).

It listens on ``/hand/command`` (PointStamped) when the human is ``remote``: the browser's
drag moves the hand. The task tree manager serves ``/task_tree/adjust`` on the same bus,
and publishes ``/task_tree/state`` and ``/task_tree/events`` itself.

Publishing never waits for a subscriber: the bus callbacks of the web gateway only enqueue.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cobench.experiments.scenarios.config import MODE_SCENARIOS, SCENARIOS, Policy, ScenarioConfig
from cobench.experiments.scenarios.runner import TASK, Episode
from cobench.planning import Mode
from cobench.runtime.bus import Bus, Subscription
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.nodes.messages import HAND_TOPIC, Time
from cobench.sim import layout

log = logging.getLogger(__name__)

WORKBENCH_TOPIC = "/workbench/state"
FORCE_TOPIC = "/social_force/human"
DECISION_TOPIC = "/planner/decision"
EVENTS_TOPIC = "/scenario/events"
KINECT_TOPIC = "/kinect/points"
HAND_COMMAND_TOPIC = "/hand/command"

STATE_PERIOD = 1.0 / 25.0
KINECT_PERIOD = 1.0
_TIME_SLACK = 1e-6
"""Simulated time is a sum of 10 ms ticks, so it lands a rounding error short of a period's
end; without this slack a 40 ms period would often last 50 ms (20 Hz instead of 25)."""
KINECT_POINTS = 4000
"""Points of the published cloud (a random subset, the same for every frame)."""


@dataclass(frozen=True, slots=True)
class LiveOptions:
    """What the live demo plays.

    Attributes:
        mode: the robot's mode (student, peer, instructor).
        scenario: fig4, fig5 or fig6 (default: the mode's).
        human: ``scripted`` (the scenario's human) or ``remote`` (the browser drives the hand).
        seed: the episode's seed.
        speed: simulated seconds per wall second.
        max_time: simulated seconds the episode may last.
        kinect: publish the virtual Kinect's cloud.
    """

    mode: str = "peer"
    scenario: str | None = None
    human: str = "scripted"
    seed: int = 0
    speed: float = 1.0
    max_time: float = 600.0
    kinect: bool = True

    def __post_init__(self) -> None:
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


class LiveDemo:
    """Steps an episode in real time on ``bus`` and publishes it (see the module doc)."""

    def __init__(self, options: LiveOptions, bus: Bus, database: Path) -> None:
        self.options = options
        self.bus = bus
        assert options.scenario is not None
        config = ScenarioConfig(
            options.scenario, seed=options.seed, policy=Policy.SOCIAL, max_time=options.max_time
        )
        self.episode = Episode(config, database, bus=bus, human=options.human)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._subscriptions: list[Subscription] = []
        self._published_events = 0
        self._decisions = 0
        self._next_state = 0.0
        self._next_kinect = 0.0
        self._last_sample = -math.inf
        self._cloud_rows: np.ndarray | None = None
        bench = self.episode.bench
        body = bench.mujoco.mjtObj.mjOBJ_BODY
        self._link_bodies = {
            arm: [bench.mujoco.mj_name2id(bench.model, body, f"{arm}_link_{k}") for k in range(6)]
            for arm in layout.ARM_NAMES
        }
        self.error: BaseException | None = None
        """What stopped the loop, if it failed."""

    # -- lifecycle ----------------------------------------------------------------------

    def start(self) -> LiveDemo:
        """Start stepping (in a thread) and listening for hand commands."""
        if self.options.human == "remote":
            self._subscriptions.append(self.bus.subscribe(HAND_COMMAND_TOPIC, self._on_hand))
        self._thread = threading.Thread(target=self._loop, name="cobench-live", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop stepping, stop listening, free the episode."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
            self._thread = None
        for subscription in self._subscriptions:
            subscription.close()
        self._subscriptions = []
        self.episode.close()

    def __enter__(self) -> LiveDemo:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- input --------------------------------------------------------------------------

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
        episode = self.episode
        start_wall = time.monotonic()
        start_sim = episode.bench.time
        try:
            while not self._stop.is_set():
                if episode.finished:
                    self._publish(force=True)
                    self._stop.wait(0.2)
                    continue
                episode.step()
                self._publish()
                ahead = (episode.bench.time - start_sim) / self.options.speed - (
                    time.monotonic() - start_wall
                )
                if ahead > 0:
                    self._stop.wait(ahead)
        except BaseException as error:  # report it; the web page shows the last state
            log.exception("the live episode stopped")
            self.error = error

    def _publish(self, force: bool = False) -> None:
        episode = self.episode
        t = episode.bench.time
        events = episode.events
        while self._published_events < len(events):
            self.bus.publish(EVENTS_TOPIC, encode(events[self._published_events]))
            self._published_events += 1
        robot = episode.robot
        if robot.decisions != self._decisions and robot.decision is not None:
            self._decisions = robot.decisions
            self.bus.publish(DECISION_TOPIC, encode(robot.decision.to_dict()), lossy=True)
        sample = episode.last_sample
        if sample is not None and sample[0] != self._last_sample:
            self._last_sample = sample[0]
            self.bus.publish(HAND_TOPIC, encode(_point_stamped(*sample)), lossy=True)
        if t >= self._next_state - _TIME_SLACK or force:
            self._next_state = t + STATE_PERIOD
            self.bus.publish(WORKBENCH_TOPIC, encode(self.workbench_state()), lossy=True)
            ellipses = episode.field.ellipses(now=t)
            ellipse = ellipses.get("human")
            message = {"agent": "human", "t": t, "ellipse": ellipse and ellipse.to_dict()}
            self.bus.publish(FORCE_TOPIC, encode(message), lossy=True)
        if self.options.kinect and t >= self._next_kinect - _TIME_SLACK:
            self._next_kinect = t + KINECT_PERIOD
            self.bus.publish(KINECT_TOPIC, encode(self.kinect_cloud()), lossy=True)

    def workbench_state(self) -> dict[str, Any]:
        """What the live workbench page draws, now."""
        episode = self.episode
        bench = episode.bench
        arms = {}
        for arm in layout.ARM_NAMES:
            data = bench.data
            links = [data.xpos[body].tolist() for body in self._link_bodies[arm]]
            job = episode.robot.job(arm)
            arms[arm] = {
                "links": links,
                "tcp": bench.arm(arm).end_effector_position().tolist(),
                "moving": bench.arm(arm).is_commanded(),
                "job": None if job is None else {"work": job[0].value, "node": job[1]},
            }
        return {
            "t": bench.time,
            "mode": episode.config.mode.value,
            "scenario": episode.config.scenario,
            "human": self.options.human,
            "completed": episode.completed_at is not None,
            "blocks": {
                name: {
                    "position": bench.block_position(name).tolist(),
                    "quat": bench.block_quat(name).tolist(),
                }
                for name in layout.BLOCK_NAMES
            },
            "arms": arms,
            "hand": bench.hand_position().tolist(),
            "min_separation": None
            if math.isinf(episode.min_separation)
            else episode.min_separation,
        }

    def kinect_cloud(self) -> dict[str, Any]:
        """The virtual Kinect's cloud, a fixed random subset of ``KINECT_POINTS`` points."""
        cloud = self.episode.bench.camera().capture()
        n = len(cloud)
        if self._cloud_rows is None or self._cloud_rows.max(initial=0) >= n:
            rng = np.random.default_rng(0)
            self._cloud_rows = np.sort(rng.choice(n, size=min(KINECT_POINTS, n), replace=False))
        rows = self._cloud_rows[self._cloud_rows < n]
        points = np.round(cloud.xyz[rows].astype(np.float64), 4)
        colors = cloud.rgb[rows]
        return {"t": self.episode.bench.time, "points": points.tolist(), "colors": colors.tolist()}


def _point_stamped(t: float, position: np.ndarray) -> dict[str, Any]:
    """``geometry_msgs/PointStamped`` of a hand sample at sim time ``t``."""
    stamp = Time.from_seconds(t)
    return {
        "header": {"stamp": {"sec": stamp.sec, "nanosec": stamp.nanosec}, "frame_id": "world"},
        "point": {"x": float(position[0]), "y": float(position[1]), "z": float(position[2])},
    }


def demo_database() -> Path:
    """The demo's task tree database, in the per-user data directory."""
    from cobench.runtime.paths import data_dir

    folder = data_dir() / "demo"
    folder.mkdir(parents=True, exist_ok=True)
    return folder / f"{TASK}.taskdb"
