"""``cobench node KIND ...``: one runtime component as its own process on a Zenoh bus.

Kinds: ``taskmanager`` (the task tree manager, as ``cobench taskmanager``), ``social-force``
(hand positions in, ``/social_force/<agent>`` out), ``hand-tracker`` (point clouds from a
camera, a recording or the simulated Kinect in, ``/hand/position`` out), ``gateway`` (the
rosbridge WebSocket gateway onto the bus), ``foxglove`` (the bus live in Foxglove),
``planner`` (hand samples and the task tree in, ``/planner/decision`` out), a scenario's two
halves, ``sim`` (the workbench and the scripted human; the clock) and ``executive`` (the
robot's executive, stepped by ``sim``): see ``cobench.scenarios.distributed``; and
``sim-arm --ros`` (the simulated arms as ros2_control arms behind a rosbridge server of their
own, not on the bus: docs/hardware.md).

Every node joins the bus the same way. ``--listen`` (repeatable) is where it accepts
connections: by default an ephemeral loopback port, so that peers told about it (Zenoh's gossip)
can reach it; ``--connect`` (repeatable) is a peer to join through: by default
``tcp/127.0.0.1:7447`` when neither is given. The task manager is the exception, with the
defaults of ``cobench taskmanager`` (it listens on 7447 and connects nowhere). Listening
anywhere but loopback needs ``--token`` (or ``$COBENCH_TOKEN``), checked before anything
starts; with a token, peers without it cannot connect.

SIGINT and SIGTERM stop a node cleanly (exit 0). Exit 2: it could not start (bad arguments,
no token, the peer unreachable). Each prints one line starting with ``<kind> node ready:`` once
it serves (the task manager: ``task tree manager:``).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

from cobench.apps.cli import options
from cobench.apps.cli.tasktree import add_authenticate_argument, run_manager
from cobench.runtime.nodes.serve import DEFAULT_ENDPOINT, EPHEMERAL, BusOptions
from cobench.scenarios.config import SCENARIOS, Policy
from cobench.scenarios.node_kinds import EpisodeOptions, ExecutiveNodeOptions, SimNodeOptions

if TYPE_CHECKING:
    from cobench.perception.camera_source import CameraSpec

_DESCRIPTION = (__doc__ or "").split("\n\n", 1)[-1].rstrip("\n")


def add_parser(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``node`` (with one sub-command per kind) on the ``cobench`` parser."""
    node = commands.add_parser(
        "node",
        help="run one runtime component as its own process over Zenoh",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    configure(node)


def configure(
    parser: argparse.ArgumentParser,
) -> argparse._SubParsersAction[argparse.ArgumentParser]:
    """Add the kinds as sub-commands of ``parser``; their sub-commands (``choices``: each
    kind's parser, in order)."""
    kinds = parser.add_subparsers(dest="kind", metavar="KIND", required=True)

    manager = kinds.add_parser(
        "taskmanager",
        help="the task tree manager (as cobench taskmanager)",
        description="Serves /task_tree/adjust and /task_tree/get, publishes /task_tree/state "
        "and /task_tree/events, persisting every accepted change to SQLite first.",
    )
    manager.add_argument("--task", default="construction", help="shipped task name or a path")
    manager.add_argument("--db", type=Path, help="SQLite file (default: per-user data dir)")
    bus_arguments(
        manager,
        f"endpoint to listen on (repeatable; default {DEFAULT_ENDPOINT})",
        manager_key=False,
    )
    add_authenticate_argument(manager)
    manager.set_defaults(handler=run_manager)

    force = kinds.add_parser(
        "social-force",
        help="hand positions in, /social_force/<agent> out",
        description="Estimates an agent's social force from its hand samples and publishes "
        "the ellipse after every sample.",
    )
    force.add_argument("--agent", default="human", help="whose hand it is (default human)")
    force.add_argument("--dims", type=int, choices=[2, 3], default=2, help="2: the table plane")
    force.add_argument("--source", default="/hand/position", help="the hand topic")
    force.add_argument(
        "--lead", type=float, default=1.0, help="inertia steps the ellipse is projected (1)"
    )
    force.add_argument(
        "--min-axis",
        type=float,
        default=0.01,
        metavar="M",
        help="the ellipse's smallest semi-axis, m (0.01; a scenario robot uses a hand's extent)",
    )
    force.add_argument(
        "--sim-time",
        action="store_true",
        help="simulation: also publish the estimate at every /clock tick (reliably)",
    )
    bus_arguments(force)
    force.set_defaults(handler=run_social_force)

    tracker = kinds.add_parser(
        "hand-tracker",
        help="point clouds in (a camera, a recording or the simulated Kinect), /hand/position out",
        description="Tracks the gloved hand in every frame and publishes /hand/position. "
        "--camera names the source: realsense (an Intel RealSense; realsense:FILE plays a "
        "recording of one), kinect (the original Kinect through libfreenect; kinect:DIR plays "
        "a fakenect dump), ros:ws://HOST:PORT/TOPIC (a sensor_msgs/PointCloud2 topic through "
        "a rosbridge server), mcap:FILE (recorded PointCloud2 messages) or sim (the simulated "
        "Kinect while a scripted human points at the blocks; MuJoCo, offscreen). A RealSense "
        "or a Kinect needs --calibration, the camera's pose on the table (cobench calibrate "
        "camera); ROS and MCAP clouds are taken as in the world frame without one. A "
        "recording plays at its own pace and exits 0 at its end (unless --loop).",
    )
    source = tracker.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--camera",
        type=_camera,
        metavar="SOURCE",
        help="realsense[:RECORDING] | kinect[:DUMP] | ros:ws://HOST:PORT/TOPIC | mcap:FILE | sim",
    )
    source.add_argument("--mcap", type=Path, help="as --camera mcap:FILE")
    source.add_argument("--sim", action="store_true", help="as --camera sim")
    tracker.add_argument(
        "--calibration",
        type=Path,
        metavar="FILE",
        help="the camera's pose on the table (cobench calibrate camera --out FILE); required "
        "for realsense and kinect",
    )
    tracker.add_argument(
        "--intrinsics",
        type=_intrinsics,
        metavar="FX,FY,CX,CY",
        help="kinect: its depth image's, in pixels (default: the Kinect's nominal 525,525,"
        "319.5,239.5)",
    )
    tracker.add_argument("--topic", help="mcap: the cloud topic (default: the first one)")
    tracker.add_argument("--loop", action="store_true", help="a recording: play it again")
    tracker.add_argument("--script", type=Path, help="sim: a human script (YAML or JSON)")
    tracker.add_argument("--rate", type=float, default=30.0, help="sim: frames per second")
    tracker.add_argument("--seed", type=int, default=0, help="sim: the workbench's seed")
    tracker.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="a recording or sim: times real time; 0: as fast as possible",
    )
    tracker.add_argument("--output", default="/hand/position", help="the hand topic")
    bus_arguments(tracker)
    tracker.set_defaults(handler=run_hand_tracker)

    sim_arm = kinds.add_parser(
        "sim-arm",
        help="the simulated arms as ros2_control arms behind a rosbridge server",
        description="Steps the simulated workbench in real time and serves its two arms as a "
        "ros2_control arm is served: /<arm>/joint_states out, /<arm>/arm_controller/"
        "joint_trajectory and /<arm>/gripper_controller/commands in, on its own rosbridge "
        "WebSocket (no Zenoh bus). cobench.hardware.RosArmController drives them as it drives "
        "a lab's arms (docs/hardware.md).",
    )
    sim_arm.add_argument(
        "--ros", action="store_true", required=True,
        help="serve the ROS interfaces (the only ones it has; required so the command says so)",
    )  # fmt: skip
    sim_arm.add_argument("--host", default="127.0.0.1", help="WebSocket address (loopback)")
    sim_arm.add_argument("--port", type=int, default=9090, help="WebSocket port (9090; 0: any)")
    sim_arm.add_argument(
        "--profile",
        default="youbot-sim",
        metavar="NAME|FILE",
        help="the arms' ROS profile: youbot-sim (default: the driver's names, the model's "
        "limits), youbot, or a YAML file",
    )
    sim_arm.add_argument("--speed", type=float, default=1.0, help="times real time (1)")
    sim_arm.add_argument("--seed", type=int, default=0, help="the workbench's seed")
    options.add_token(sim_arm, "the secret rosbridge clients present (needed beyond loopback)")
    sim_arm.set_defaults(handler=run_sim_arm)

    gateway = kinds.add_parser(
        "gateway",
        help="the rosbridge v2 WebSocket gateway onto the bus",
        description="Serves rosbridge v2 (roslibjs, roslibpy) at ws://HOST:PORT/ for the "
        "topics and services of docs/web.md. Beyond loopback, both the WebSocket and the "
        "Zenoh side need --token (clients: ws://HOST:PORT/?token=SECRET).",
    )
    gateway.add_argument("--host", default="127.0.0.1", help="WebSocket address (loopback)")
    gateway.add_argument("--port", type=int, default=9090, help="WebSocket port (9090)")
    gateway.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        help="a web origin whose pages may connect (repeatable; e.g. http://127.0.0.1:8080)",
    )
    gateway.add_argument(
        "--agent-key",
        action="append",
        default=[],
        dest="agent_keys",
        metavar="AGENT=KEY",
        help="sign the web users' /task_tree/adjust calls as AGENT with KEY (cobench agent-key "
        "AGENT), for a manager run with --authenticate, and refuse every agent not given "
        "(repeatable; default: $COBENCH_GATEWAY_KEYS as AGENT=KEY,AGENT=KEY, which keeps the "
        "keys out of the process list)",
    )
    bus_arguments(gateway)
    gateway.set_defaults(handler=run_gateway)

    foxglove = kinds.add_parser(
        "foxglove",
        help="the bus live in Foxglove: its topics and the workbench's 3-D scene",
        description="Serves the Foxglove WebSocket protocol at ws://HOST:PORT with the "
        "channels a recording holds (typed ones in CDR with their ros2msg schemas, the others "
        "as JSON) and /workbench/scene, the workbench as a 3-D scene. Open Foxglove, choose "
        "'Open connection', 'Foxglove WebSocket', and enter the URL. Loopback only: the "
        "protocol has no authentication (use an SSH tunnel from elsewhere).",
    )
    foxglove.add_argument("--host", default="127.0.0.1", help="WebSocket address (loopback)")
    foxglove.add_argument("--port", type=int, default=8765, help="WebSocket port (8765)")
    bus_arguments(foxglove)
    foxglove.set_defaults(handler=run_foxglove)

    planner = kinds.add_parser(
        "planner",
        help="hand samples and the task tree in, /planner/decision out",
        description="Keeps the human's social force from the hand stream, follows the task "
        "tree, scores the skill nodes' keyframes and publishes a RolePlanner decision after "
        "every hand sample (/planner/decision); a quiet hand stream publishes "
        '{"stale": true} on /planner/status.',
    )
    planner.add_argument(
        "--mode", choices=["student", "peer", "instructor"], default="peer", help="behaviour"
    )
    planner.add_argument("--agent", default="robot", help="the deciding agent (robot)")
    planner.add_argument("--role", help="act as holding this role while the tree shows none")
    planner.add_argument("--seed", type=int, default=0, help="tie-breaking seed")
    planner.add_argument(
        "--order", help="instructor: skill node ids to teach, comma-separated (tree order)"
    )
    planner.add_argument(
        "--stale-after",
        type=float,
        default=0.15,
        help="seconds without a hand sample before /planner/status says stale (0.15)",
    )
    planner.add_argument("--min-force", type=float, help="student threshold (0.2)")
    planner.add_argument("--abort-threshold", type=float, help="peer abort margin (0.3)")
    planner.add_argument("--halt-threshold", type=float, help="peer halt level (-0.5)")
    planner.add_argument("--trigger-threshold", type=float, help="instructor trigger (0.5)")
    planner.add_argument("--source", default="/hand/position", help="the hand topic")
    planner.add_argument("--library", help="skill library directory (default: shipped skills)")
    bus_arguments(planner)
    planner.set_defaults(handler=run_planner)

    add_scenario_kinds(kinds)
    return kinds


def add_scenario_kinds(kinds: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``sim`` and ``executive``, a scenario's two halves, to the ``cobench node`` kinds."""
    sim = kinds.add_parser(
        "sim",
        help="the simulated workbench and scripted human of a scenario; the clock",
        description="Plays a scenario's episode (MuJoCo workbench, scripted human) with the "
        "other nodes: publishes /clock and /hand/position every tick and steps the executive "
        "node in lockstep. Waits for a task tree manager with a fresh tree, the executive "
        "node (same scenario arguments) and, unless --policy random, a social force node "
        "with --sim-time. Writes the episode's JSON (as cobench run --json) to --result and "
        "exits 0 once the episode has ended.",
    )
    add_scenario_arguments(sim)
    sim.add_argument("--result", type=Path, help="where to write the episode's JSON")
    sim.add_argument(
        "--journal",
        type=Path,
        help="the episode's journal: a sim node started again on it (after a crash) "
        "replays the episode to where the last one died and goes on; a journal of "
        "another episode is refused",
    )
    sim.add_argument(
        "--wait-for-recorder",
        action="store_true",
        help="before the first tick, also wait for cobench record (/recorder/status), so the "
        "recording has the whole episode",
    )
    bus_arguments(sim)
    sim.set_defaults(handler=run_sim)

    executive = kinds.add_parser(
        "executive",
        help="the robot's cooperative executive of a scenario, stepped by the sim node",
        description="Serves /executive/robot/tick: the robot's planner and executive, "
        "driving the sim node's arms and the task tree, on the social force node's estimate "
        "for each tick. Takes the sim node's scenario arguments.",
    )
    add_scenario_arguments(executive)
    executive.add_argument(
        "--journal",
        type=Path,
        help="its ticks' journal: an executive node started again on it (after a crash) "
        "makes the dead one's ticks again and goes on where it was; a journal of another "
        "episode is refused",
    )
    bus_arguments(executive)
    executive.set_defaults(handler=run_executive)


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The episode's arguments, shared by the ``sim`` and ``executive`` kinds (read back by
    :func:`episode_options`)."""
    parser.add_argument("scenario", choices=tuple(SCENARIOS), help="which scenario")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episode (default 0)")
    parser.add_argument(
        "--policy", choices=[p.value for p in Policy], default="social", help="who decides"
    )
    parser.add_argument("--max-time", type=float, default=120.0, help="simulated seconds")
    parser.add_argument("--order", help="fig6: skill node ids to teach, comma-separated")


def bus_arguments(
    parser: argparse.ArgumentParser, listen_help: str | None = None, *, manager_key: bool = True
) -> None:
    """``--bus``, ``--listen``, ``--connect`` and ``--token``: how every kind joins the bus,
    and, but for the manager itself, ``--manager-key`` (read back by :func:`bus_options`)."""
    parser.add_argument("--bus", choices=["zenoh"], default="zenoh", help="transport (zenoh)")
    parser.add_argument(
        "--listen",
        action="append",
        default=[],
        help=listen_help or f"endpoint to listen on (repeatable; default {EPHEMERAL})",
    )
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        help=f"peer to join through (repeatable; default {DEFAULT_ENDPOINT} when neither "
        "--listen nor --connect is given)",
    )
    options.add_token(
        parser,
        "shared secret; required to listen beyond loopback (default: $COBENCH_TOKEN, "
        "which keeps it out of the process list)",
    )
    if manager_key:
        options.add_manager_key(parser)


def bus_options(args: argparse.Namespace) -> BusOptions:
    """Where a node joins the bus, from its :func:`bus_arguments`."""
    return BusOptions(
        listen=tuple(args.listen),
        connect=tuple(args.connect),
        token=args.token,
        manager_key=getattr(args, "manager_key", None),
    )


def run_social_force(args: argparse.Namespace) -> int:
    """``cobench node social-force``."""
    from cobench.runtime.nodes.kinds import social_force

    options = social_force.SocialForceOptions(
        agent=args.agent,
        dims=args.dims,
        source=args.source,
        lead=args.lead,
        min_axis=args.min_axis,
        sim_time=args.sim_time,
        bus=bus_options(args),
    )
    return social_force.run_social_force(options)


def _camera(text: str) -> CameraSpec:
    """``--camera``'s value; argparse's error (naming the forms) if it is none of them."""
    from cobench.perception.camera_source import parse_camera

    try:
        return parse_camera(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _intrinsics(text: str) -> tuple[float, float, float, float]:
    """``--intrinsics FX,FY,CX,CY``: four positive numbers of pixels."""
    try:
        fx, fy, cx, cy = (float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected FX,FY,CX,CY (four numbers of pixels), got {text!r}"
        ) from None
    if not all(math.isfinite(v) and v > 0 for v in (fx, fy, cx, cy)):
        raise argparse.ArgumentTypeError(f"FX,FY,CX,CY must be positive pixels, got {text!r}")
    return fx, fy, cx, cy


def hand_tracker_camera(args: argparse.Namespace) -> CameraSpec:
    """The camera of ``hand-tracker``'s arguments (``--mcap FILE`` and ``--sim`` are
    ``--camera mcap:FILE`` and ``--camera sim``)."""
    from cobench.perception.camera_source import CameraSpec

    if args.camera is not None:
        camera: CameraSpec = args.camera
        return camera
    if args.mcap is not None:
        return CameraSpec("mcap", path=args.mcap)
    return CameraSpec("sim")


def run_hand_tracker(args: argparse.Namespace) -> int:
    """``cobench node hand-tracker``."""
    from cobench.runtime.nodes.kinds import hand_tracker

    options = hand_tracker.HandTrackerOptions(
        camera=hand_tracker_camera(args),
        calibration=args.calibration,
        intrinsics=args.intrinsics,
        topic=args.topic,
        loop=args.loop,
        script=args.script,
        rate=args.rate,
        seed=args.seed,
        speed=args.speed,
        output=args.output,
        bus=bus_options(args),
    )
    return hand_tracker.run_hand_tracker(options)


def run_sim_arm(args: argparse.Namespace) -> int:
    """``cobench node sim-arm --ros``."""
    from cobench.runtime.ros_arms.node import SimArmOptions, run_sim_arms

    return run_sim_arms(
        SimArmOptions(
            host=args.host,
            port=args.port,
            token=args.token,
            profile=args.profile,
            speed=args.speed,
            seed=args.seed,
        )
    )


def run_gateway(args: argparse.Namespace) -> int:
    """``cobench node gateway``."""
    from cobench.runtime.nodes.kinds import gateway

    options = gateway.GatewayOptions(
        host=args.host,
        port=args.port,
        allow_origin=tuple(args.allow_origin),
        agent_keys=tuple(args.agent_keys),
        bus=bus_options(args),
    )
    return gateway.run_gateway(options)


def run_foxglove(args: argparse.Namespace) -> int:
    """``cobench node foxglove``."""
    from cobench.runtime.nodes.kinds import foxglove

    options = foxglove.FoxgloveOptions(host=args.host, port=args.port, bus=bus_options(args))
    return foxglove.run_foxglove(options)


def run_planner(args: argparse.Namespace) -> int:
    """``cobench node planner``."""
    from cobench.runtime.nodes.kinds import planner

    order = None if args.order is None else tuple(n.strip() for n in args.order.split(",") if n)
    options = planner.PlannerOptions(
        mode=args.mode,
        agent=args.agent,
        role=args.role,
        seed=args.seed,
        order=order,
        stale_after=args.stale_after,
        min_force=args.min_force,
        abort_threshold=args.abort_threshold,
        halt_threshold=args.halt_threshold,
        trigger_threshold=args.trigger_threshold,
        source=args.source,
        library=args.library,
        bus=bus_options(args),
    )
    return planner.run_planner(options)


def episode_options(args: argparse.Namespace) -> EpisodeOptions:
    """The episode of :func:`add_scenario_arguments`'s arguments."""
    return EpisodeOptions(
        scenario=args.scenario,
        seed=args.seed,
        policy=args.policy,
        max_time=args.max_time,
        order=args.order,
    )


def run_sim(args: argparse.Namespace) -> int:
    """``cobench node sim``."""
    from cobench.scenarios.distributed.sim_node import run_sim_node

    options = SimNodeOptions(
        episode=episode_options(args),
        result=args.result,
        journal=args.journal,
        wait_for_recorder=args.wait_for_recorder,
        bus=bus_options(args),
    )
    return run_sim_node(options)


def run_executive(args: argparse.Namespace) -> int:
    """``cobench node executive``."""
    from cobench.scenarios.distributed.executive_node import run_executive_node

    options = ExecutiveNodeOptions(episode_options(args), bus_options(args), args.journal)
    return run_executive_node(options)
