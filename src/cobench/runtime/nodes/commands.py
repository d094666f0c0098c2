"""``cobench node KIND ...``: one runtime component as its own process on a Zenoh bus.

Kinds: ``taskmanager`` (the task tree manager, as ``cobench taskmanager``), ``social-force``
(hand positions in, ``/social_force/<agent>`` out), ``hand-tracker`` (point clouds from an MCAP
recording or the simulated Kinect in, ``/hand/position`` out), ``gateway`` (the rosbridge
WebSocket gateway onto the bus), ``planner`` (hand samples and the task tree in,
``/planner/decision`` out), and a scenario's two halves, ``sim`` (the workbench and the
scripted human; the clock) and ``executive`` (the robot's executive, stepped by ``sim``): see
``cobench.scenarios.distributed``.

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

Without the ``cobench`` command wired up, ``python -m cobench.runtime.nodes.commands KIND ...``
is the same thing.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cobench.runtime.signals import stop_on_signals

if TYPE_CHECKING:
    from cobench.runtime.bus import Bus
    from cobench.runtime.zenoh_bus import ZenohOptions

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where a node connects when told neither ``--listen`` nor ``--connect``."""

EPHEMERAL = "tcp/127.0.0.1:0"
"""Where a node listens unless told: any free loopback port."""

KINDS = (
    "taskmanager",
    "social-force",
    "hand-tracker",
    "gateway",
    "planner",
    "sim",
    "executive",
)
"""The node kinds, as ``cobench node KIND`` takes them."""


_DESCRIPTION = (__doc__ or "").split("\n\n", 1)[-1].split("\n\nWithout", 1)[0]


# -- the parser --------------------------------------------------------------------------------


def add_parser(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``node`` (with one sub-command per kind) on the ``cobench`` parser."""
    node = commands.add_parser(
        "node",
        help="run one runtime component as its own process over Zenoh",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    configure(node)


def build_parser(parser_class: type[argparse.ArgumentParser] = argparse.ArgumentParser) -> Any:
    """The ``node`` parser on its own (``python -m cobench.runtime.nodes.commands``)."""
    parser = parser_class(prog="cobench node", description="Run one runtime component.")
    configure(parser)
    return parser


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the kinds as sub-commands of ``parser``."""
    kinds = parser.add_subparsers(dest="kind", metavar="KIND", required=True)

    manager = kinds.add_parser(
        "taskmanager",
        help="the task tree manager (as cobench taskmanager)",
        description="Serves /task_tree/adjust and /task_tree/get, publishes /task_tree/state "
        "and /task_tree/events, persisting every accepted change to SQLite first.",
    )
    manager.add_argument("--task", default="construction", help="shipped task name or a path")
    manager.add_argument("--db", type=Path, help="SQLite file (default: per-user data dir)")
    _bus_arguments(manager, f"endpoint to listen on (repeatable; default {DEFAULT_ENDPOINT})")
    from cobench.apps.cli.tasktree import add_authenticate_argument

    add_authenticate_argument(manager)
    manager.set_defaults(handler=run_taskmanager)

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
        "--sim-time",
        action="store_true",
        help="simulation: also publish the estimate at every /clock tick (reliably)",
    )
    _bus_arguments(force)
    force.set_defaults(handler=run_social_force)

    tracker = kinds.add_parser(
        "hand-tracker",
        help="point clouds in (MCAP recording or simulated Kinect), /hand/position out",
        description="Tracks the gloved hand in every frame and publishes /hand/position. "
        "--mcap plays a recording of sensor_msgs/PointCloud2 (in world coordinates) at its "
        "own pace and exits 0 at its end (unless --loop); --sim renders the simulated "
        "Kinect while a scripted human points at the blocks (MuJoCo, offscreen).",
    )
    source = tracker.add_mutually_exclusive_group(required=True)
    source.add_argument("--mcap", type=Path, help="an MCAP file of PointCloud2 messages")
    source.add_argument("--sim", action="store_true", help="the simulated Kinect (MuJoCo)")
    tracker.add_argument("--topic", help="--mcap: the cloud topic (default: the first one)")
    tracker.add_argument("--loop", action="store_true", help="--mcap: play it again at the end")
    tracker.add_argument("--script", type=Path, help="--sim: a human script (YAML or JSON)")
    tracker.add_argument("--rate", type=float, default=30.0, help="--sim: frames per second")
    tracker.add_argument("--seed", type=int, default=0, help="--sim: the workbench's seed")
    tracker.add_argument(
        "--speed", type=float, default=1.0, help="times real time; 0: as fast as possible"
    )
    tracker.add_argument("--output", default="/hand/position", help="the hand topic")
    _bus_arguments(tracker)
    tracker.set_defaults(handler=run_hand_tracker)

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
    _bus_arguments(gateway)
    gateway.set_defaults(handler=run_gateway)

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
    _bus_arguments(planner)
    planner.set_defaults(handler=run_planner)

    from cobench.scenarios.node_kinds import add_node_kinds

    add_node_kinds(kinds, _bus_arguments)  # sim and executive: a scenario's two halves


def _bus_arguments(parser: argparse.ArgumentParser, listen_help: str | None = None) -> None:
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
    parser.add_argument(
        "--token",
        default=os.environ.get("COBENCH_TOKEN"),
        help="shared secret; required to listen beyond loopback (default: $COBENCH_TOKEN, "
        "which keeps it out of the process list)",
    )


def endpoints(args: argparse.Namespace) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(listen, connect) of a node after the defaults (see the module doc)."""
    listen, connect = list(args.listen), list(args.connect)
    if args.kind == "taskmanager":
        return tuple(listen or [DEFAULT_ENDPOINT]), tuple(connect)
    if not listen and not connect:
        connect = [DEFAULT_ENDPOINT]
    return tuple(listen or [EPHEMERAL]), tuple(connect)


# -- running a node ----------------------------------------------------------------------------


class _Node:
    """What a running node gives back: how to stop it, and whether it ended by itself."""

    def __init__(self, close: Callable[[], None], done: threading.Event | None = None) -> None:
        self.close = close
        self.done = done


def _options(args: argparse.Namespace) -> ZenohOptions:
    from cobench.runtime.zenoh_bus import ZenohOptions

    listen, connect = endpoints(args)
    return ZenohOptions(listen=listen, connect=connect, token=args.token)


def _serve(
    args: argparse.Namespace,
    start: Callable[[Bus, threading.Event], _Node],
    describe: str,
    check: Callable[[], None] | None = None,
) -> int:
    """Check, open the bus, start the node, wait for a signal (or its end), stop: exit code.
    The signal handlers are installed before anything is opened."""
    with stop_on_signals() as stop:
        return _serve_until(args, start, describe, check, stop)


def _serve_until(
    args: argparse.Namespace,
    start: Callable[[Bus, threading.Event], _Node],
    describe: str,
    check: Callable[[], None] | None,
    stop: threading.Event,
) -> int:
    from cobench.runtime.endpoints import EndpointError
    from cobench.runtime.zenoh_bus import ZenohBus

    name = f"cobench node {args.kind}"
    try:
        options = _options(args)
        if check is not None:
            check()
    except (EndpointError, ValueError, FileNotFoundError) as error:
        print(f"{name}: {error}", file=sys.stderr)
        return 2
    try:
        bus = ZenohBus(options)
    except (ConnectionError, OSError) as error:
        print(f"{name}: {error}", file=sys.stderr)
        return 2
    try:
        node = start(bus, stop)
    except Exception as error:
        print(f"{name}: could not start: {error}", file=sys.stderr)
        bus.close()
        return 2
    where = f"listening on {', '.join(options.listen)}"
    if options.connect:
        where += f", joined through {', '.join(options.connect)}"
    print(f"{args.kind} node ready: {describe}; {where}", flush=True)
    try:
        while not stop.wait(0.5 if node.done is not None else None):
            if node.done is not None and node.done.is_set():
                break
    finally:
        node.close()
        bus.close()
    return 0


NodeHandle = _Node
"""What a node's ``start`` gives back to :func:`serve`: its ``close``, and an event set when
it ended by itself (``None``: it runs until stopped)."""

serve = _serve
"""Check, open the bus, start a node, wait for a signal or its end, stop it: the exit code."""


def run_taskmanager(args: argparse.Namespace) -> int:
    """``cobench taskmanager`` with these arguments."""
    from cobench.apps.cli.tasktree import run_manager

    listen, connect = endpoints(args)
    return run_manager(
        argparse.Namespace(
            task=args.task,
            db=args.db,
            listen=list(listen),
            connect=list(connect),
            token=args.token,
            authenticate=args.authenticate,
            auth_secret=args.auth_secret,
        )
    )


def run_social_force(args: argparse.Namespace) -> int:
    """The social force node until SIGINT or SIGTERM."""

    def start(bus: Bus, stop: threading.Event) -> _Node:
        from cobench.runtime.nodes.social_force import SocialForceNode
        from cobench.socialforce import SocialForceParams

        params = SocialForceParams(lead=args.lead)
        node = SocialForceNode(
            bus, args.agent, params, dims=args.dims, source=args.source, sim_time=args.sim_time
        )
        return _Node(node.close)

    return _serve(args, start, f"{args.source} -> /social_force/{args.agent}")


def run_planner(args: argparse.Namespace) -> int:
    """The planner node until SIGINT or SIGTERM."""
    from cobench.planning import PlannerParams

    thresholds = {
        name: getattr(args, name)
        for name in ("min_force", "abort_threshold", "halt_threshold", "trigger_threshold")
        if getattr(args, name) is not None
    }
    order = None if args.order is None else [n.strip() for n in args.order.split(",") if n]
    holder: dict[str, PlannerParams] = {}

    def check() -> None:
        holder["params"] = PlannerParams(**thresholds)
        if not (args.stale_after > 0):
            raise ValueError(f"--stale-after must be > 0 s, got {args.stale_after}")

    def start(bus: Bus, stop: threading.Event) -> _Node:
        from cobench.runtime.nodes.planner import PlannerNode

        node = PlannerNode(
            bus,
            args.mode,
            agent=args.agent,
            role=args.role,
            params=holder["params"],
            seed=args.seed,
            preferred_order=order,
            stale_after=args.stale_after,
            source=args.source,
            library_dir=args.library,
        ).start()
        return _Node(node.close)

    held = f", holding {args.role}" if args.role else ""
    return _serve(
        args,
        start,
        f"agent {args.agent!r}, mode {args.mode}{held}, {args.source} -> /planner/decision",
        check,
    )


def run_gateway(args: argparse.Namespace) -> int:
    """The rosbridge gateway until SIGINT or SIGTERM."""
    from cobench.runtime.auth import parse_agent_keys
    from cobench.runtime.endpoints import require_token_beyond_loopback

    host = f"[{args.host}]" if ":" in args.host else args.host
    from_env = os.environ.get("COBENCH_GATEWAY_KEYS")
    try:
        if args.agent_keys:
            keys: dict[str, str] | None = parse_agent_keys(args.agent_keys, "--agent-key")
        elif from_env:
            keys = parse_agent_keys(from_env.split(","), "$COBENCH_GATEWAY_KEYS")
        else:
            keys = None
    except ValueError as error:
        print(f"cobench node gateway: {error}", file=sys.stderr)
        return 2
    agents = "" if keys is None else ", signing as " + ", ".join(repr(a) for a in sorted(keys))

    def check() -> None:
        require_token_beyond_loopback([f"tcp/{host}:{args.port}"], args.token)
        if not 0 <= args.port <= 65535:
            raise ValueError(f"--port must be 0 to 65535, got {args.port}")

    def start(bus: Bus, stop: threading.Event) -> _Node:
        # The gateway lives with the web apps; only this command reaches up to it.
        from cobench.runtime.rosbridge.gateway import RosbridgeGateway, RosbridgeServer

        gateway = RosbridgeGateway(bus, keys=keys)
        try:
            server = RosbridgeServer(
                gateway,
                host=args.host,
                port=args.port,
                token=args.token,
                allowed_origins=args.allow_origin,
            ).start()
        except BaseException:
            gateway.close()
            raise

        def close() -> None:
            server.stop()
            gateway.close()

        return _Node(close)

    return _serve(args, start, f"rosbridge on ws://{host}:{args.port}/{agents}", check)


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


def run_hand_tracker(args: argparse.Namespace) -> int:
    """The hand tracker node: until the recording ends (``--mcap``), SIGINT or SIGTERM."""

    def check() -> None:
        if args.speed < 0:
            raise ValueError(f"--speed must be >= 0 (0: as fast as possible), got {args.speed}")
        if args.mcap is not None and not args.mcap.is_file():
            raise FileNotFoundError(f"no MCAP file at {args.mcap}")
        if args.sim and not args.rate > 0:
            raise ValueError(f"--rate must be > 0 frames per second, got {args.rate}")
        if args.script is not None and not args.script.is_file():
            raise FileNotFoundError(f"no human script at {args.script}")

    def start(bus: Bus, stop: threading.Event) -> _Node:
        done = threading.Event()
        play = _play_mcap if args.mcap is not None else _play_sim
        frames = play(args, bus, stop)
        thread = threading.Thread(
            target=_run_frames, args=(frames, stop, done), name="hand-tracker", daemon=True
        )
        thread.start()

        def close() -> None:
            stop.set()
            thread.join(timeout=10.0)

        return _Node(close, done)

    what = f"{args.mcap}" if args.mcap is not None else "the simulated Kinect"
    return _serve(args, start, f"{what} -> {args.output}", check)


def _run_frames(frames: Callable[[], bool], stop: threading.Event, done: threading.Event) -> None:
    try:
        while not stop.is_set() and frames():
            pass
    except Exception as error:  # reported, and the node ends (non-zero by the supervisor's eye)
        print(f"cobench node hand-tracker: {error}", file=sys.stderr, flush=True)
    finally:
        done.set()


class _Pace:
    """Sleeps so that stamps advance with the wall clock at ``speed`` (0: never sleeps)."""

    def __init__(self, speed: float, stop: threading.Event) -> None:
        self.speed = speed
        self.stop = stop
        self._origin: tuple[float, float] | None = None

    def reset(self) -> None:
        self._origin = None

    def wait_for(self, t: float) -> None:
        if self.speed <= 0:
            return
        if self._origin is None:
            self._origin = (t, time.monotonic())
            return
        t0, wall0 = self._origin
        delay = wall0 + (t - t0) / self.speed - time.monotonic()
        if delay > 0:
            self.stop.wait(delay)


def _play_mcap(args: argparse.Namespace, bus: Bus, stop: threading.Event) -> Callable[[], bool]:
    from cobench.perception import HandTracker
    from cobench.perception.mcap_source import McapCloudSource
    from cobench.runtime.nodes.hand_tracker import HandTrackerNode

    node = HandTrackerNode(bus, HandTracker(), topic=args.output)
    pace = _Pace(args.speed, stop)
    state = {"source": McapCloudSource(args.mcap, args.topic)}

    def frame() -> bool:
        cloud = state["source"]()
        if cloud is None:
            state["source"].close()
            if not args.loop:
                print(f"end of {args.mcap}: {node.published} hand messages", flush=True)
                return False
            state["source"] = McapCloudSource(args.mcap, args.topic)
            node.tracker = HandTracker()
            pace.reset()
            return True
        pace.wait_for(float(cloud.t))
        if not stop.is_set():
            node.on_cloud(cloud)
        return True

    return frame


def _play_sim(args: argparse.Namespace, bus: Bus, stop: threading.Event) -> Callable[[], bool]:
    import numpy as np

    from cobench.perception import HandTracker, TrackerParams
    from cobench.runtime.nodes.hand_tracker import HandTrackerNode
    from cobench.scene import layout
    from cobench.sim.human import HumanScript, SimulatedHuman
    from cobench.sim.workbench import Workbench

    if args.script is not None:
        script = HumanScript.from_file(args.script)
    else:
        script = HumanScript.from_dict(DEFAULT_SIM_SCRIPT, source="the default script")
    bench = Workbench(seed=args.seed)
    camera = bench.camera()
    rng = np.random.default_rng(args.seed)
    tracker = HandTracker(TrackerParams(viewpoint=layout.KINECT_POSITION))
    node = HandTrackerNode(bus, tracker, topic=args.output)
    pace = _Pace(args.speed, stop)
    period = 1.0 / args.rate
    state = {"human": SimulatedHuman(bench, script, rng)}

    def frame() -> bool:
        if state["human"].finished:
            state["human"] = SimulatedHuman(bench, script, rng)
        state["human"].update()
        bench.step(period)
        pace.wait_for(bench.time)
        if not stop.is_set():
            node.on_cloud(camera.capture())
        return True

    return frame


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m cobench.runtime.nodes.commands KIND ...``."""
    args = build_parser().parse_args(argv)
    return int(args.handler(args))


if __name__ == "__main__":
    sys.exit(main())
