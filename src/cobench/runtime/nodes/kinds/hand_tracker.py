"""The hand tracker node as its own process: point clouds in, ``/hand/position`` out, one
message a frame (:class:`~cobench.runtime.nodes.hand_tracker.HandTrackerNode`).

The clouds come from a camera (``cobench.perception.camera_source``): a RealSense, a Kinect,
a ROS 2 ``PointCloud2`` topic through rosbridge, or a recording (an MCAP file of
``PointCloud2``, a RealSense recording, a fakenect dump), played at its own pace and ending
with it unless looped; or from the simulated Kinect while a scripted human points at the
blocks (MuJoCo, offscreen). A real camera's points are moved onto the table by its
calibration file, and the tracker looks along the camera's line of sight from its position
there.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cobench.perception.camera_source import CameraSpec
from cobench.runtime.nodes.serve import BusOptions, NodeHandle, serve
from cobench.runtime.pacing import Pacer

if TYPE_CHECKING:
    from cobench.runtime.bus import Bus
    from cobench.runtime.nodes.hand_history import HandHistory

Frames = tuple[Callable[[], bool], Callable[[], None]]
"""One frame's work (False: the stream has ended), and what releases the camera."""


@dataclass(frozen=True, slots=True)
class HandTrackerOptions:
    """Where the clouds come from, how fast, and where the hand goes.

    Attributes:
        camera: the source (``--camera``).
        calibration: a real camera's pose on the table (``CameraPose`` YAML); required for a
            RealSense or a Kinect, optional for ROS and MCAP clouds (without it they are taken
            as in the world frame).
        intrinsics: ``kinect``: its depth image's (fx, fy, cx, cy) in pixels (None: nominal).
        topic: ``mcap``: the cloud topic (None: the first one).
        loop: a recording: play it again at its end instead of ending.
        script: ``sim``: a human script (YAML or JSON; None: :data:`DEFAULT_SIM_SCRIPT`).
        rate: ``sim``: frames per second.
        seed: ``sim``: the workbench's seed.
        speed: a recording or ``sim``: times real time; 0: as fast as possible.
        output: the hand topic.
        bus: where it joins the bus.
    """

    camera: CameraSpec
    calibration: Path | None
    intrinsics: tuple[float, float, float, float] | None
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
    """The hand tracker node: until a recording ends, SIGINT or SIGTERM; the exit code.

    Refused before anything starts (exit 2, one line saying why): a camera whose SDK is
    missing (naming the extra to install), a calibration file that does not parse or is
    missing where needed, a recording that is not there."""
    camera = options.camera

    def check() -> None:
        from cobench.perception.camera_source import (
            MissingExtraError,
            camera_transform,
            check_camera,
        )

        if options.speed < 0:
            raise ValueError(f"--speed must be >= 0 (0: as fast as possible), got {options.speed}")
        if camera.kind == "sim" and not options.rate > 0:
            raise ValueError(f"--rate must be > 0 frames per second, got {options.rate}")
        if options.script is not None and not options.script.is_file():
            raise FileNotFoundError(f"no human script at {options.script}")
        if options.intrinsics is not None and camera.kind != "kinect":
            raise ValueError("--intrinsics is for --camera kinect (a RealSense reports its own)")
        camera_transform(camera, options.calibration)
        try:
            check_camera(camera)
        except MissingExtraError as error:
            raise ValueError(str(error)) from None

    def start(bus: Bus, stop: threading.Event) -> NodeHandle:
        from cobench.runtime.nodes.hand_history import HandHistory, serve_hand_history

        done = threading.Event()
        history = HandHistory()  # for a social force node that starts late
        serving = serve_hand_history(bus, history, options.output)
        try:
            if camera.kind == "sim":
                frames = _play_sim(options, bus, stop, history)
            else:
                frames = _play_camera(options, bus, stop, history)
        except BaseException:
            serving.close()
            raise
        thread = threading.Thread(
            target=_run_frames, args=(frames, stop, done), name="hand-tracker", daemon=True
        )
        thread.start()

        def close() -> None:
            stop.set()
            thread.join(timeout=10.0)
            serving.close()

        return NodeHandle(close, done)

    return serve(
        "hand-tracker", options.bus, start, f"{camera.describe()} -> {options.output}", check
    )


def _run_frames(frames: Frames, stop: threading.Event, done: threading.Event) -> None:
    """Frames until the stream ends or the node stops; the camera is released here, by the
    thread that reads it."""
    frame, release = frames
    try:
        while not stop.is_set() and frame():
            pass
    except Exception as error:  # reported, and the node ends (non-zero by the supervisor's eye)
        print(f"cobench node hand-tracker: {error}", file=sys.stderr, flush=True)
    finally:
        try:
            release()
        finally:
            done.set()


def _play_camera(
    options: HandTrackerOptions, bus: Bus, stop: threading.Event, history: HandHistory
) -> Frames:
    """A camera or a recording: each cloud tracked as it comes, a recording paced by its
    clouds' times (a live camera paces itself) and played again with ``loop``."""
    from cobench.perception import HandTracker, TrackerParams
    from cobench.perception.camera_source import camera_transform, open_camera
    from cobench.runtime.nodes.hand_tracker import HandTrackerNode
    from cobench.scene.camera import CameraIntrinsics

    camera = options.camera
    transform = camera_transform(camera, options.calibration)
    viewpoint = None
    if transform is not None:  # the camera's position on the table
        x, y, z = (float(v) for v in transform[:3, 3])
        viewpoint = (x, y, z)
    params = TrackerParams(viewpoint=viewpoint)
    intrinsics = None
    if options.intrinsics is not None:
        intrinsics = CameraIntrinsics(640, 480, *options.intrinsics)

    def open_source() -> Any:
        return open_camera(camera, transform, topic=options.topic, intrinsics=intrinsics)

    node = HandTrackerNode(bus, HandTracker(params), topic=options.output, history=history)
    pace = Pacer(options.speed, stop)
    source = open_source()

    def frame() -> bool:
        nonlocal source
        cloud = source()
        if cloud is None:
            if not (options.loop and camera.recording):
                print(f"end of {camera.describe()}: {node.published} hand messages", flush=True)
                return False
            source.close()
            source = open_source()
            node.tracker = HandTracker(params)
            pace.reset()
            return True
        pace.wait_for(float(cloud.t))
        if not stop.is_set():
            node.on_cloud(cloud)
        return True

    return frame, lambda: source.close()


def _play_sim(
    options: HandTrackerOptions, bus: Bus, stop: threading.Event, history: HandHistory
) -> Frames:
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

    return frame, bench.close
