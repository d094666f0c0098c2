"""The hand tracker node as its own process: point clouds in, ``/hand/position`` out, one
message a frame (:class:`~cobench.runtime.nodes.hand_tracker.HandTrackerNode`).

The clouds come from an MCAP recording of ``sensor_msgs/PointCloud2`` (in world coordinates),
played at its own pace (it ends with the recording unless looped), or from the simulated
Kinect while a scripted human points at the blocks (MuJoCo, offscreen).
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cobench.runtime.nodes.serve import BusOptions, NodeHandle, serve
from cobench.runtime.pacing import Pacer

if TYPE_CHECKING:
    from cobench.runtime.bus import Bus
    from cobench.runtime.nodes.hand_history import HandHistory


@dataclass(frozen=True, slots=True)
class HandTrackerOptions:
    """Where the clouds come from, how fast, and where the hand goes.

    Attributes:
        mcap: an MCAP file of PointCloud2 messages (None: the simulated Kinect).
        sim: the simulated Kinect (with ``mcap`` None).
        topic: ``mcap``: the cloud topic (None: the first one).
        loop: ``mcap``: play it again at its end instead of ending.
        script: ``sim``: a human script (YAML or JSON; None: :data:`DEFAULT_SIM_SCRIPT`).
        rate: ``sim``: frames per second.
        seed: ``sim``: the workbench's seed.
        speed: times real time; 0: as fast as possible.
        output: the hand topic.
        bus: where it joins the bus.
    """

    mcap: Path | None
    sim: bool
    topic: str | None
    loop: bool
    script: Path | None
    rate: float
    seed: int
    speed: float
    output: str
    bus: BusOptions


DEFAULT_SIM_SCRIPT: dict[str, Any] = {
    "name": "pointing at the blocks",
    "actions": [
        {"action": "point", "target": [0.15, 0.0], "duration": 1.5, "label": "blue"},
        {"action": "pause", "duration": 0.5},
        {"action": "point", "target": [-0.38, 0.04], "duration": 1.5, "label": "red"},
        {"action": "pause", "duration": 0.5},
        {"action": "point", "target": [-0.10, 0.02], "duration": 1.5, "label": "green"},
        {"action": "reach", "target": [0.0, -0.33, 0.12], "duration": 1.0, "label": "back"},
    ],
}
"""The simulated human of ``hand-tracker --sim`` without ``--script``: points at each block in
turn and comes back, again and again."""


def run_hand_tracker(options: HandTrackerOptions) -> int:
    """The hand tracker node: until the recording ends (``mcap``), SIGINT or SIGTERM; the exit
    code."""

    def check() -> None:
        if options.speed < 0:
            raise ValueError(f"--speed must be >= 0 (0: as fast as possible), got {options.speed}")
        if options.mcap is not None and not options.mcap.is_file():
            raise FileNotFoundError(f"no MCAP file at {options.mcap}")
        if options.sim and not options.rate > 0:
            raise ValueError(f"--rate must be > 0 frames per second, got {options.rate}")
        if options.script is not None and not options.script.is_file():
            raise FileNotFoundError(f"no human script at {options.script}")

    def start(bus: Bus, stop: threading.Event) -> NodeHandle:
        from cobench.runtime.nodes.hand_history import HandHistory, serve_hand_history

        done = threading.Event()
        history = HandHistory()  # for a social force node that starts late
        serving = serve_hand_history(bus, history, options.output)
        if options.mcap is not None:
            frames = _play_mcap(options.mcap, options, bus, stop, history)
        else:
            frames = _play_sim(options, bus, stop, history)
        thread = threading.Thread(
            target=_run_frames, args=(frames, stop, done), name="hand-tracker", daemon=True
        )
        thread.start()

        def close() -> None:
            stop.set()
            thread.join(timeout=10.0)
            serving.close()

        return NodeHandle(close, done)

    what = f"{options.mcap}" if options.mcap is not None else "the simulated Kinect"
    return serve("hand-tracker", options.bus, start, f"{what} -> {options.output}", check)


def _run_frames(frames: Callable[[], bool], stop: threading.Event, done: threading.Event) -> None:
    try:
        while not stop.is_set() and frames():
            pass
    except Exception as error:  # reported, and the node ends (non-zero by the supervisor's eye)
        print(f"cobench node hand-tracker: {error}", file=sys.stderr, flush=True)
    finally:
        done.set()


def _play_mcap(
    path: Path,
    options: HandTrackerOptions,
    bus: Bus,
    stop: threading.Event,
    history: HandHistory,
) -> Callable[[], bool]:
    from cobench.perception import HandTracker
    from cobench.perception.mcap_source import McapCloudSource
    from cobench.runtime.nodes.hand_tracker import HandTrackerNode

    node = HandTrackerNode(bus, HandTracker(), topic=options.output, history=history)
    pace = Pacer(options.speed, stop)
    source = McapCloudSource(path, options.topic)

    def frame() -> bool:
        nonlocal source
        cloud = source()
        if cloud is None:
            source.close()
            if not options.loop:
                print(f"end of {path}: {node.published} hand messages", flush=True)
                return False
            source = McapCloudSource(path, options.topic)
            node.tracker = HandTracker()
            pace.reset()
            return True
        pace.wait_for(float(cloud.t))
        if not stop.is_set():
            node.on_cloud(cloud)
        return True

    return frame


def _play_sim(
    options: HandTrackerOptions, bus: Bus, stop: threading.Event, history: HandHistory
) -> Callable[[], bool]:
    import numpy as np

    from cobench.perception import HandTracker, TrackerParams
    from cobench.runtime.nodes.hand_tracker import HandTrackerNode
    from cobench.scene import layout
    from cobench.sim.human import HumanScript, SimulatedHuman
    from cobench.sim.workbench import Workbench

    if options.script is not None:
        script = HumanScript.from_file(options.script)
    else:
        script = HumanScript.from_dict(DEFAULT_SIM_SCRIPT, source="the default script")
    bench = Workbench(seed=options.seed)
    camera = bench.camera()
    rng = np.random.default_rng(options.seed)
    tracker = HandTracker(TrackerParams(viewpoint=layout.KINECT_POSITION))
    node = HandTrackerNode(bus, tracker, topic=options.output, history=history)
    pace = Pacer(options.speed, stop)
    period = 1.0 / options.rate
    human = SimulatedHuman(bench, script, rng)

    def frame() -> bool:
        nonlocal human
        if human.finished:
            human = SimulatedHuman(bench, script, rng)
        human.update()
        bench.step(period)
        pace.wait_for(bench.time)
        if not stop.is_set():
            node.on_cloud(camera.capture())
        return True

    return frame
