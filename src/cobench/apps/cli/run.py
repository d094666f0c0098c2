"""``cobench run fig4|fig5|fig6``: play one of the paper's figures on the simulated workbench.

``--distributed`` plays the same episode with each node in its own process
(:mod:`cobench.scenarios.distributed`); the JSON gains ``"processes"``.

``--json`` prints one JSON object (the :class:`ScenarioResult`), nothing else, on stdout;
without it a line per event and a summary. A student run (fig4) that completes keeps the
order the robot was led through the skills as the task's learned preferred ordering
(``--save-order`` says where; default the per-user data directory), and an instructor run
(fig6) teaches from it with ``--order learned``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from cobench.apps.cli import options
from cobench.scenarios.config import SCENARIOS, Policy, ScenarioConfig
from cobench.scenarios.ordering import (
    LearnedOrdering,
    OrderingError,
    check_order,
    check_teachable,
    load_ordering,
    ordering_path,
    save_ordering,
    teachable,
)


def add_parser(commands: Any) -> None:
    """Add ``run`` to the ``cobench`` subcommands."""
    run = commands.add_parser(
        "run",
        help="play a scenario: a figure of the paper (fig4 student, fig5 peer, fig6 "
        "instructor) or roles (a person who changes role)",
        description="Plays one scenario on the simulated workbench with a simulated person "
        "(who sees only what a person at the table sees) and prints what happened: fig4, the "
        "robot as a student led by gestures; fig5, the robot and the human as peers; fig6, "
        "the robot teaching in staged demonstrations; roles, one person who learns a step, "
        "teaches one, then works alongside (the robot starts a student; --policy roles lets "
        "it follow). Exit 0 when the scenario completed, 1 when it did not.",
    )
    run.add_argument("scenario", choices=list(SCENARIOS), help="which scenario")
    options.add_seed(run, "seed of the episode (default 0)")
    run.add_argument(
        "--policy",
        choices=[p.value for p in Policy],
        default=Policy.SOCIAL.value,
        help="the paper's planner (social, default) or a baseline (proximity, fixed-order, "
        "oracle, random; instructor: full-demo, no-demo; docs/evaluation.md); beyond the "
        "paper: intent (student, peer; docs/intent.md), roles (every mode: the mode follows "
        "the person's role; docs/roles.md)",
    )
    options.add_json(run)
    options.add_hand(run)
    run.add_argument(
        "--max-time", type=float, default=120.0, help="simulated seconds at most (default 120)"
    )
    run.add_argument(
        "--order",
        help="fig6: what to teach, in order: 'learned' (the ordering a fig4 run kept) or "
        "comma-separated skill node ids (default: the paper's order)",
    )
    run.add_argument(
        "--save-order",
        type=Path,
        help="fig4: where to keep the learned ordering (default: the per-user data directory)",
    )
    run.add_argument(
        "--order-file",
        type=Path,
        help="fig6 with --order learned: the ordering file to read (default: where fig4 keeps it)",
    )
    options.add_record(
        run,
        "record every topic of the episode to an MCAP file, in simulated time (the hand "
        "as geometry_msgs/PointStamped, the rest as JSON); cobench replay FILE.mcap makes its "
        "decisions again. With --distributed, a cobench record process records the bus",
    )
    run.add_argument(
        "--reinforce",
        type=Path,
        metavar="DIR",
        help="count every execution whose goal the world confirmed into the skill library in "
        "DIR (shipped skills are copied in first; cobench skill show NAME --library DIR shows "
        "the counts)",
    )
    run.add_argument(
        "--distributed",
        action="store_true",
        help="run each node (task tree manager, social force, executive, simulator) as its "
        "own process over Zenoh on loopback, supervised; the same episode, plus "
        '"processes" in the JSON',
    )
    run.add_argument(
        "--arms",
        choices=("sim", "ros"),
        default="sim",
        help="ros: the robot's executive drives the arms over ROS, as it would a lab's "
        "ros2_control arms (RosArmController through a loopback rosbridge server in front of "
        "the simulated arms; docs/hardware.md); sim (default): it drives them directly",
    )
    run.add_argument(
        "--arm-profile",
        default="youbot-sim",
        metavar="NAME|FILE",
        help="--arms ros: the arms' ROS profile, a shipped one (youbot-sim, default; youbot) "
        "or a YAML file",
    )
    run.set_defaults(handler=main)


def _order(args: argparse.Namespace) -> tuple[str, ...] | None:
    if args.order is None:
        return None
    from cobench.scenarios.robot import TASK, task_plans
    from cobench.tasks import load_task_definition

    definition = load_task_definition(TASK)
    plans = task_plans()
    if args.order == "learned":
        path = args.order_file or ordering_path(TASK)
        lessons = teachable(load_ordering(path, definition).order, plans)
        if not lessons:
            raise OrderingError(f"{path}: the learned ordering has no skill to demonstrate")
        return check_order(lessons, definition)
    order = check_order(
        [part.strip() for part in args.order.split(",") if part.strip()], definition
    )
    return check_teachable(order, plans)


def main(args: argparse.Namespace) -> int:
    """Run the scenario; print the result; keep a learned ordering."""
    from cobench.scenarios.episode import run_scenario
    from cobench.scenarios.robot import TASK

    if args.order is not None and args.scenario != "fig6":
        print("cobench run: --order applies to fig6 (the instructor) only", file=sys.stderr)
        return 2
    try:
        order = _order(args)
        config = ScenarioConfig(
            args.scenario,
            seed=args.seed,
            policy=Policy(args.policy),
            order=order,
            max_time=args.max_time,
            hand=args.hand,
        )
    except (OrderingError, ValueError) as error:
        print(f"cobench run: {error}", file=sys.stderr)
        return 2
    if args.reinforce is not None and (args.distributed or args.record is not None):
        print(
            "cobench run: --reinforce counts an embedded run's executions; it cannot be "
            "combined with --distributed or --record",
            file=sys.stderr,
        )
        return 2
    robot = None
    if args.arms == "ros":
        if args.distributed or args.record is not None or args.reinforce is not None:
            print(
                "cobench run: --arms ros drives an embedded run's arms; it cannot be combined "
                "with --distributed, --record or --reinforce",
                file=sys.stderr,
            )
            return 2
        from cobench.hardware.profile import ProfileError, profile_argument
        from cobench.scenarios.ros_arms import ros_arms_robot

        try:
            robot = ros_arms_robot(profile_argument(args.arm_profile))
        except ProfileError as error:
            print(f"cobench run: {error}", file=sys.stderr)
            return 2
    if args.distributed:
        from cobench.runtime.recording import RecordingError
        from cobench.scenarios.distributed import run_distributed

        try:
            out = run_distributed(config, record=args.record)
        except (RecordingError, ValueError) as error:  # refused before any process starts
            print(f"cobench run: {error}", file=sys.stderr)
            return 2
        except RuntimeError as error:
            print(f"cobench run: {error}", file=sys.stderr)
            return 1
    elif args.record is None:
        out = run_scenario(config, reinforce=args.reinforce, robot=robot).to_dict()
    else:
        from cobench.runtime.recording import RecordingError

        try:
            out = run_scenario(config, record=args.record).to_dict()
        except RecordingError as error:
            print(f"cobench run: {error}", file=sys.stderr)
            return 2
    saved: Path | None = None
    save_error = ""
    learned = tuple(out["learned_order"])
    if learned and out["completed"]:
        path = args.save_order or ordering_path(TASK)
        source = f"cobench run {args.scenario} --seed {args.seed}"
        try:
            saved = save_ordering(LearnedOrdering(TASK, learned, source), path)
        except OSError as error:
            save_error = f"cobench run: could not keep the learned ordering in {path}: {error}"
    if args.json:
        print(json.dumps(out))
    else:
        _print_episode(args, config, out, saved)
    if save_error:
        print(save_error, file=sys.stderr)
        return 1
    return 0 if out["completed"] else 1


def _print_episode(
    args: argparse.Namespace, config: ScenarioConfig, out: dict[str, Any], saved: Path | None
) -> None:
    for event in out["events"]:
        extra = {k: v for k, v in event.items() if k not in ("t", "agent", "type", "node")}
        details = " ".join(f"{k}={v}" for k, v in extra.items() if k != "reason")
        print(
            f"{event['t']:8.2f}  {event['agent']:<9} {event['type']:<17} "
            f"{event['node'] or '':<12} {details}"
        )
    verdict = "completed" if out["completed"] else "did not complete"
    separation = out["min_separation"]
    print(
        f"{args.scenario} ({config.mode.value}, {config.policy.value}, seed {args.seed}): "
        f"{verdict} at {out['sim_time']:.2f} s; closest the hand came to a moving arm: "
        f"{'never near' if separation is None else f'{separation * 100:.1f} cm'}"
    )
    for process in out.get("processes", ()):
        print(
            f"process {process['name']}: pid {process['pid']}, {process['restarts']} "
            f"restart(s), exit {process['exit']}"
        )
    if saved is not None:
        print(f"learned ordering {list(out['learned_order'])} kept in {saved}")
    if args.record is not None:
        print(f"recorded to {args.record}")
