"""The ``cobench`` command: ``cobench demo`` runs the main job; ``--help`` lists the rest."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from cobench import __version__


def _demo(args: argparse.Namespace) -> int:
    from cobench.experiments.live_force import LiveViewOptions, run

    tty = sys.stdout.isatty()
    options = LiveViewOptions(
        seed=args.seed,
        speed=args.speed,
        loops=args.loops,
        color=tty and not args.plain,
        animate=tty and not args.plain,
    )
    try:
        run(options)
    except KeyboardInterrupt:
        return 130
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cobench",
        description="Social-force-driven human-robot collaboration (Hayes & Scassellati).",
    )
    parser.add_argument("--version", action="version", version=f"cobench {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    demo = commands.add_parser(
        "demo",
        help="live social force of a scripted hand over the workbench table",
        description="Runs the social force estimator on a scripted 30 Hz hand track (seeded "
        "tracker noise) and shows the field, the ellipse and the force at the task's landmarks.",
    )
    demo.add_argument("--seed", type=int, default=0, help="seed of the tracker noise (default 0)")
    demo.add_argument(
        "--speed", type=float, default=1.0, help="1 = real time, 0 = as fast as possible"
    )
    demo.add_argument("--loops", type=int, default=1, help="how many times to run the script")
    demo.add_argument(
        "--plain", action="store_true", help="no colour or animation (one frame per second)"
    )
    demo.set_defaults(handler=_demo)

    from cobench.runtime.tasktree.commands import add_commands

    add_commands(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return int(args.handler(args))


if __name__ == "__main__":
    sys.exit(main())
