"""The ``cobench`` command: ``cobench demo`` runs the main job; ``--help`` lists the rest."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from cobench import __version__
from cobench.apps.cli import options


def _demo(args: argparse.Namespace) -> int:
    if not args.terminal:
        from cobench.apps.cli.demo import run_demo

        return run_demo(args)
    tty = sys.stdout.isatty()
    fancy = tty and not args.plain
    try:
        if args.view == "hand":
            from cobench.apps.views.hand_force import HandForceViewOptions, run

            run(
                HandForceViewOptions(
                    args.seed, args.speed, loops=args.loops, color=fancy, animate=fancy
                )
            )
            return 0
        from cobench.apps.views.workbench import WorkbenchViewOptions
        from cobench.apps.views.workbench import run as run_workbench

        done = run_workbench(
            WorkbenchViewOptions(
                args.seed, args.speed, fps=10.0 if fancy else 1.0, color=fancy, animate=fancy
            )
        )
    except KeyboardInterrupt:
        return 130
    return 0 if all(done.values()) else 1


def _train(args: argparse.Namespace) -> int:
    from cobench.apps.cli.train import main as train

    return train(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cobench",
        description="Social-force-driven human-robot collaboration (Hayes & Scassellati).",
    )
    parser.add_argument("--version", action="version", version=f"cobench {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    demo = commands.add_parser(
        "demo",
        help="the collaborative workbench in the browser (http://127.0.0.1:8080)",
        description="Runs everything in one process: the simulated workbench (MuJoCo) playing "
        "the mode's scenario in real time with the planner in charge, the task tree manager, "
        "the skill-training service, the rosbridge gateway (ws://127.0.0.1:9090/) and the "
        "pages: task tree, live workbench with the social force field, skill training, "
        "virtual Kinect. --human remote lets you be the human by dragging the hand. "
        "--terminal shows the scripted build in the terminal instead (exit 0 once built; "
        "--view hand: the social force of a scripted hand alone).",
    )
    from cobench.apps.cli.demo import add_arguments as add_web_arguments

    add_web_arguments(demo)
    demo.add_argument(
        "--terminal", action="store_true", help="the terminal view instead of the web demo"
    )
    demo.add_argument(
        "--view",
        choices=["workbench", "hand"],
        default="workbench",
        help="--terminal: what to show",
    )
    options.add_seed(demo, "the episode's seed (default 0)")
    demo.add_argument(
        "--speed", type=float, default=1.0, help="1 = real time, 0 = as fast as possible"
    )
    demo.add_argument("--loops", type=int, default=1, help="--view hand: repetitions")
    demo.add_argument(
        "--plain", action="store_true", help="no colour or animation (one frame per second)"
    )
    demo.set_defaults(handler=_demo)

    train = commands.add_parser(
        "train",
        help="teach a skill kinesthetically on the simulated arm (commands on stdin)",
        description="Jog the simulated arm in joint or Cartesian space, set keyframes, finish "
        "to save. Teaching an existing skill again merges the demonstration into it.",
    )
    train.add_argument("name", help="the skill's name")
    train.add_argument("--arm", choices=["left_arm", "right_arm"], default="left_arm")
    train.add_argument("--reference", help="default object keyframes are relative to")
    train.add_argument("--library", help="skill library directory (default: per-user)")
    train.set_defaults(handler=_train)

    evaluate = commands.add_parser(
        "eval",
        help="measure a component against the simulator's truth (eval tracker)",
        description="Evaluations on the simulated workbench; each prints its figures.",
    )
    from cobench.apps.experiments.eval_tracker import add_command as add_tracker_eval

    add_tracker_eval(evaluate.add_subparsers(dest="evaluation", metavar="WHAT", required=True))

    from cobench.apps.cli.tasktree import add_commands

    add_commands(commands)
    from cobench.apps.cli.skills import add_commands as add_skill_commands

    add_skill_commands(commands)
    from cobench.apps.cli.run import add_parser as add_run

    add_run(commands)
    from cobench.apps.cli.experiment import add_parser as add_experiment

    add_experiment(commands)
    from cobench.apps.cli.recording import add_parser as add_recording

    add_recording(commands)
    from cobench.apps.cli.node import add_parser as add_node

    add_node(commands)
    from cobench.apps.cli.launch import add_parser as add_launch

    add_launch(commands)
    from cobench.apps.cli.soak import add_parser as add_soak

    add_soak(commands)
    from cobench.apps.cli.calibrate import add_parser as add_calibrate

    add_calibrate(commands)
    from cobench.apps.cli.estop import add_parser as add_estop

    add_estop(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(args.handler(args))
    except BrokenPipeError:  # the reader went away (``cobench ... | head``): not an error
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
