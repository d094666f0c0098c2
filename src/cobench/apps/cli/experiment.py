"""``cobench experiment``: the command line of
:func:`cobench.apps.experiments.sweep.run_experiment`."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TextIO

from cobench.apps.cli import options
from cobench.apps.experiments import sweep


def add_parser(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``experiment`` among the ``cobench`` subcommands."""
    experiment = commands.add_parser(
        "experiment",
        help="the paper's planner against the baselines on randomized episodes",
        description="Plays N randomized episodes (a seeded human speed, reaction time, gesture "
        "noise and block positions each) of one mode's scenario under the paper's planner "
        "(social) and the baselines (random roles without social force; lead 2), the same "
        "episodes for every policy, across the cores. Writes episodes.csv, episodes.json, "
        "summary.json and one PNG per metric into --out, and prints a table of the policies "
        "(or, with --json, the summary as one JSON object). The files depend only on the "
        "arguments.",
    )
    experiment.add_argument(
        "--mode", required=True, choices=sweep.MODES, help="the robot's mode (fig4, fig5, fig6)"
    )
    experiment.add_argument(
        "--episodes", type=int, default=20, help="episodes per policy (default 20)"
    )
    options.add_seed(experiment, "first episode's seed (default 0)")
    experiment.add_argument(
        "--out", type=Path, help="output directory (default experiments-out/<mode>)"
    )
    experiment.add_argument(
        "--jobs", type=int, help="worker processes (default: one per core; 1: in this process)"
    )
    experiment.add_argument(
        "--json", action="store_true", help="print the summary as one JSON object on stdout"
    )
    experiment.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    options.add_hand(experiment)
    # ``handler`` is what ``cobench.apps.cli.parser.main`` calls; ``func`` names the same function.
    experiment.set_defaults(handler=main, func=main)


def main(args: argparse.Namespace) -> int:
    """Run the experiment ``args`` describe; 0 when it ran, 2 on a bad argument."""
    out = args.out if args.out is not None else Path("experiments-out") / args.mode
    try:
        report = sweep.run_experiment(
            args.mode,
            args.episodes,
            args.seed,
            out,
            jobs=args.jobs,
            progress=not args.no_progress,
            hand=args.hand,
        )
    except ValueError as error:
        print(f"cobench experiment: error: {error}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(report.to_dict(), allow_nan=False))
    else:
        print_table(report, sys.stdout)
    return 0


def _cell(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def print_table(report: sweep.ExperimentReport, stream: TextIO) -> None:
    """A short table of the policies, for a person at a terminal."""
    header = (
        f"{'policy':<8} {'done':>7} {'time s':>8} {'conflicts':>9} {'aborts':>7} "
        f"{'stops':>6} {'idle s':>7} {'min sep m':>9}"
    )
    print(
        f"{report.mode.value} mode, {report.episodes} episodes from seed {report.seed}, "
        f"hand samples from the {report.hand}",
        file=stream,
    )
    print(header, file=stream)
    for policy in sweep.POLICIES:
        s = report.summaries[policy]
        print(
            f"{policy.value:<8} {f'{s.completed}/{s.episodes}':>7} "
            f"{_cell(s.completion_time_mean, 1):>8} {s.conflicts_mean:>9.2f} "
            f"{s.aborts_mean:>7.2f} {s.protective_stops_mean:>6.2f} {s.idle_time_mean:>7.1f} "
            f"{_cell(s.min_separation_min, 3):>9}",
            file=stream,
        )
    print(f"(means per episode; min sep is the smallest; files in {report.out})", file=stream)
