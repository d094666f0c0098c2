"""``cobench experiment`` (one mode's policies) and ``cobench study`` (a built-in study or a
study file): the command lines of :mod:`cobench.apps.experiments`."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from cobench.apps.cli import options
from cobench.apps.experiments import sweep
from cobench.apps.experiments.engine import CorruptResultError, EpisodeJobError
from cobench.apps.experiments.runner import StudyOutcome, run_study
from cobench.apps.experiments.studies import STUDIES, load_study
from cobench.apps.experiments.tables import terminal_table
from cobench.scenarios.config import ARM_READINGS

TOLERANCE = "tolerance"
"""The built-in study of sessions (learned tolerance) rather than of cells."""

ROLES = "roles"
"""The built-in study of the inferred role: the roles scenario and the paper's, each under
the fixed and the inferred mode."""


def _add_run_options(parser: argparse.ArgumentParser, episodes_help: str) -> None:
    parser.add_argument("--episodes", type=int, help=episodes_help)
    options.add_seed(parser, "first episode's seed (default 0)")
    parser.add_argument("--out", type=Path, help="output directory (default experiments-out/NAME)")
    parser.add_argument(
        "--jobs",
        type=int,
        help="local worker processes (default: one per core; 1: in this process)",
    )
    parser.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="run the episodes on the Dask cluster whose scheduler is at ADDRESS "
        "(tcp://host:8786; start one with `dask scheduler` and `dask worker ADDRESS`)",
    )
    parser.add_argument(
        "--report", action="store_true", help="also write report.html (self-contained)"
    )
    parser.add_argument(
        "--json", action="store_true", help="print study.json's object on stdout, not the tables"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    options.add_hand(parser)
    parser.add_argument(
        "--people",
        choices=list(ARM_READINGS),
        default="trail",
        help="how the simulated people read a moving arm: by where it closes in (trail, "
        "default) or by its social force, the ellipse of its gripper's motion (projection: a "
        "fig5 partner yields a block the arm's ellipse covers; the other modes' people read "
        "the arms as before); the same people either way",
    )


def add_parser(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``experiment`` and ``study`` among the ``cobench`` subcommands."""
    experiment = commands.add_parser(
        "experiment",
        help="the paper's planner against the baselines of one mode, on randomized episodes",
        description="Plays N randomized episodes (a seeded person and table each) of one "
        "mode's scenario under the paper's planner (social) and every baseline of the mode "
        "(proximity, fixed-order, oracle, random; instructor also full-demo, no-demo), the "
        "same episodes for every policy. Writes episodes/ (one file per episode: an "
        "interrupted run resumes), episodes.csv, episodes.json, study.json (means with 95 % "
        "bootstrap intervals, paired differences, Holm-adjusted Wilcoxon p-values), "
        "results.md and, with --report, report.html into --out, and prints the table.",
    )
    experiment.add_argument(
        "--mode", required=True, choices=sweep.MODES, help="the robot's mode (fig4, fig5, fig6)"
    )
    _add_run_options(experiment, f"episodes per policy (default {sweep.DEFAULT_EPISODES})")
    experiment.set_defaults(handler=main, func=main)

    study = commands.add_parser(
        "study",
        help="a whole study: the baselines of every mode, the ablations, or a study file",
        description="Plays a study: a built-in one "
        f"({', '.join(f'{name}: {s.title}' for name, s in STUDIES.items())}) or a study file "
        "(JSON or YAML: cells of mode, policy and reading; docs/evaluation.md). Writes the "
        "same files as cobench experiment into --out.",
    )
    study.add_argument(
        "study", help=f"a built-in study ({'|'.join([*STUDIES, TOLERANCE, ROLES])}) or a study file"
    )
    _add_run_options(study, "episodes per cell (default: the study's)")
    study.add_argument(
        "--sessions",
        type=int,
        help=f"{TOLERANCE} only: sessions, one person each (default 40)",
    )
    study.add_argument(
        "--length",
        type=int,
        help=f"{TOLERANCE} only: fig5 episodes per session (default 5)",
    )
    study.set_defaults(handler=study_main, func=study_main)


def _run_options(args: argparse.Namespace) -> dict[str, Any]:
    """What both commands pass on to :func:`run_study` as given on the command line."""
    return {
        "jobs": args.jobs,
        "cluster": args.cluster,
        "progress": not args.no_progress,
        "hand": args.hand,
        "people": args.people,
        "report": args.report,
    }


def _run(name: str, run: Callable[[], StudyOutcome]) -> StudyOutcome | int:
    """``run()``, or the exit status after printing why it failed as ``cobench NAME``."""
    try:
        return run()
    except (ValueError, ConnectionError, CorruptResultError) as error:
        print(f"cobench {name}: error: {error}", file=sys.stderr)
        return 2
    except EpisodeJobError as error:
        print(f"cobench {name}: {error}", file=sys.stderr)
        return 1


def _show(args: argparse.Namespace, outcome: StudyOutcome) -> int:
    if args.json:
        print(json.dumps(outcome.analysis, allow_nan=False))
        return 0
    people = "" if outcome.analysis["people"] == "trail" else ", people reading projections"
    print(
        f"{outcome.analysis['command']} (hand samples from the {outcome.analysis['hand']}{people})"
    )
    for mode in outcome.analysis["modes"]:
        print(f"\n{mode['mode']} mode ({mode['scenario']}), means per episode:")
        print(terminal_table(mode))
        for finding in mode["findings"]:
            print(f"  - {finding}")
    written = "results.md, study.json" + (", report.html" if args.report else "")
    print(f"\n(intervals and p-values in {written}; files in {outcome.out})")
    return 0


def _refused(name: str, given: Mapping[str, bool], takes: str) -> bool:
    """Whether options that do not apply to the study ``name`` were given (said on stderr)."""
    unsupported = [flag for flag, present in given.items() if present]
    if unsupported:
        print(
            f"cobench study {name}: error: {', '.join(unsupported)} do not apply to it; "
            f"it takes {takes}",
            file=sys.stderr,
        )
    return bool(unsupported)


def _common_flags(args: argparse.Namespace) -> dict[str, bool]:
    """The run options the studies of their own (tolerance, roles) do not take."""
    return {
        "--cluster": args.cluster is not None,
        "--report": args.report,
        "--hand": args.hand != "model",
        "--people": args.people != "trail",
    }


def _own_study(
    name: str, args: argparse.Namespace, run: Callable[[Path], dict[str, Any]], files: str
) -> int:
    """Run a study of its own into ``--out`` (default ``experiments-out/NAME``) and print its
    results (or its ``study.json`` with ``--json``); 2 on a bad argument."""
    out = args.out if args.out is not None else Path("experiments-out") / name
    try:
        analysis = run(out)
    except ValueError as error:
        print(f"cobench study {name}: error: {error}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(analysis, allow_nan=False))
    else:
        print((out / "results.md").read_text(encoding="utf-8"), end="")
        print(f"({files} in {out})")
    return 0


def tolerance_main(args: argparse.Namespace) -> int:
    """``cobench study tolerance``: sessions with one person each, the peer's thresholds
    fixed and learned (``cobench.apps.experiments.tolerance``)."""
    from cobench.apps.experiments.tolerance import run_tolerance_study

    flags = {"--episodes": args.episodes is not None, **_common_flags(args)}
    if _refused(TOLERANCE, flags, "--sessions, --length, --seed, --jobs, --out, --json"):
        return 2
    return _own_study(
        TOLERANCE,
        args,
        lambda out: run_tolerance_study(
            out,
            sessions=40 if args.sessions is None else args.sessions,
            length=5 if args.length is None else args.length,
            seed=args.seed,
            jobs=args.jobs,
        ),
        "study.json, sessions.json and results.md",
    )


def roles_main(args: argparse.Namespace) -> int:
    """``cobench study roles``: the robot's mode fixed and inferred from the person, in the
    roles scenario and the paper's (``cobench.apps.experiments.roles``)."""
    from cobench.apps.experiments.roles import run_roles_study

    flags = {
        "--sessions": args.sessions is not None,
        "--length": args.length is not None,
        **_common_flags(args),
    }
    if _refused(ROLES, flags, "--episodes, --seed, --jobs, --out, --json"):
        return 2
    return _own_study(
        ROLES,
        args,
        lambda out: run_roles_study(
            out,
            episodes=40 if args.episodes is None else args.episodes,
            seed=args.seed,
            jobs=args.jobs,
        ),
        "study.json, episodes.json and results.md",
    )


def main(args: argparse.Namespace) -> int:
    """Run the experiment ``args`` describe; 0 when it ran, 2 on a bad argument."""
    out = args.out if args.out is not None else Path("experiments-out") / args.mode
    episodes = sweep.DEFAULT_EPISODES if args.episodes is None else args.episodes
    outcome = _run(
        "experiment",
        lambda: sweep.run_experiment(args.mode, episodes, args.seed, out, **_run_options(args)),
    )
    return outcome if isinstance(outcome, int) else _show(args, outcome)


def study_main(args: argparse.Namespace) -> int:
    """Run the study ``args`` name; 0 when it ran, 2 on a bad argument."""
    if args.study == TOLERANCE:
        return tolerance_main(args)
    if args.study == ROLES:
        return roles_main(args)
    if args.sessions is not None or args.length is not None:
        print(
            f"cobench study: error: --sessions and --length apply to the {TOLERANCE} study "
            f"only, not to {args.study!r}",
            file=sys.stderr,
        )
        return 2
    try:
        study = load_study(args.study)
    except ValueError as error:
        print(f"cobench study: error: {error}", file=sys.stderr)
        return 2
    out = args.out if args.out is not None else Path("experiments-out") / study.name
    episodes = study.episodes if args.episodes is None else args.episodes
    command = f"cobench study {args.study} --episodes {episodes} --seed {args.seed}"
    if args.hand != "model":
        command += f" --hand {args.hand}"
    if args.people != "trail":
        command += f" --people {args.people}"
    outcome = _run(
        "study",
        lambda: run_study(
            study, out, episodes=episodes, seed=args.seed, command=command, **_run_options(args)
        ),
    )
    return outcome if isinstance(outcome, int) else _show(args, outcome)
