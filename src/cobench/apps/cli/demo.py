"""``cobench demo`` (the web demo, the default): start a :class:`DemoServer`, print where the UI
is, open it in a browser unless ``--headless``, and run until Ctrl-C or SIGTERM."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cobench.apps.cli import options
from cobench.runtime.signals import stop_on_signals
from cobench.scenarios.config import Policy
from cobench.scenarios.registry import SCENARIOS


def add_arguments(demo: argparse.ArgumentParser) -> None:
    """The web demo's options (``--terminal`` keeps the terminal view's own)."""
    demo.add_argument(
        "--mode",
        choices=["student", "peer", "instructor"],
        default="peer",
        help="the robot's behaviour (default peer)",
    )
    demo.add_argument(
        "--scenario",
        choices=list(SCENARIOS),
        help="the scenario played (default: the mode's: fig4, fig5, fig6; roles is a student "
        "mode's)",
    )
    demo.add_argument(
        "--policy",
        choices=[policy.value for policy in Policy],
        default=Policy.SOCIAL.value,
        help="the robot's policy (default social, the paper's planner); roles: its mode "
        "follows the person, and the workbench page may set it (docs/roles.md)",
    )
    demo.add_argument(
        "--human",
        choices=["scripted", "remote"],
        default="scripted",
        help="scripted: the scenario's human; remote: you, dragging the hand in the browser",
    )
    demo.add_argument("--port", type=int, default=8080, help="the UI's port (default 8080)")
    demo.add_argument(
        "--rosbridge-port", type=int, default=9090, help="the rosbridge port (default 9090)"
    )
    demo.add_argument(
        "--foxglove",
        type=int,
        nargs="?",
        const=8765,
        metavar="PORT",
        help="also serve the live episode to Foxglove (its WebSocket protocol, on loopback) at "
        "ws://127.0.0.1:PORT (default 8765): every recorded channel and the 3-D scene",
    )
    demo.add_argument("--headless", action="store_true", help="do not open a browser")
    demo.add_argument(
        "--task", type=Path, help="a task definition: the tablet alone, without a simulation"
    )
    demo.add_argument("--library", type=Path, help="the training page's skill library")
    demo.add_argument(
        "--participant",
        metavar="ID",
        help="a study's participant is the hand (with --human remote and --study): their "
        "anonymous id (e.g. P07). They see a consent screen first; the session is kept with "
        "the study's data",
    )
    demo.add_argument("--study", metavar="NAME", help="the study a --participant takes part in")
    demo.add_argument(
        "--max-time",
        type=float,
        default=600.0,
        help="simulated seconds the episode may last (default 600)",
    )
    options.add_record(
        demo,
        "record every topic of the live episode to an MCAP file (simulated time; "
        "cobench replay reproduces its decisions)",
    )


def run_demo(args: argparse.Namespace) -> int:
    """Run the web demo until interrupted; 0 on a clean stop, 2 on bad options."""
    from cobench.apps.web.demo import DemoOptions, DemoServer

    speed = 1.0 if args.speed == 0 else args.speed
    try:
        options = DemoOptions(
            mode=args.mode,
            scenario=args.scenario,
            human=args.human,
            seed=args.seed,
            speed=speed,
            port=args.port,
            rosbridge_port=args.rosbridge_port,
            task=args.task,
            library=args.library,
            record=args.record,
            participant=args.participant,
            study=args.study,
            max_time=args.max_time,
            foxglove_port=args.foxglove,
            policy=args.policy,
        )
    except ValueError as error:
        print(f"cobench demo: {error}", file=sys.stderr)
        return 2
    with stop_on_signals() as stop:
        from cobench.runtime.recording import RecordingError

        try:
            server = DemoServer(options).start()
        except (OSError, ValueError, RecordingError) as error:
            print(f"cobench demo: {error}", file=sys.stderr)
            return 2
        try:
            what = "the tablet" if options.task else f"{options.realtime.scenario} ({options.mode})"
            print(f"cobench demo: {what} at {server.url}", flush=True)
            print(f"cobench demo: rosbridge at {server.rosbridge_url}", flush=True)
            if server.foxglove is not None:
                print(f"cobench demo: Foxglove at {server.foxglove.url}", flush=True)
            if server.session is not None:
                print(
                    f"cobench demo: participant {server.session.participant}, session "
                    f"{server.session.session}: waiting for consent at {server.url}consent",
                    flush=True,
                )
            print("cobench demo: Ctrl-C to stop", flush=True)
            if not args.headless:
                import webbrowser

                webbrowser.open(server.url + "workbench")
            while not stop.wait(0.5):
                if server.realtime is not None and server.realtime.error is not None:
                    print(
                        f"cobench demo: the simulation stopped: {server.realtime.error}",
                        file=sys.stderr,
                    )
                    return 1
        finally:
            server.stop()
            if options.record is not None:
                print(f"cobench demo: recorded to {options.record}", flush=True)
    return 0
