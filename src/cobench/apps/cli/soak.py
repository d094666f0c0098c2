"""The ``cobench soak`` command."""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading

MAX_RSS_GROWTH = 0.05
"""The soak fails when a long-lived process's memory grew more than this after warm-up."""


def add_parser(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``soak`` on the ``cobench`` parser."""
    soak = commands.add_parser(
        "soak",
        help="distributed episodes back to back for hours, nodes killed at random",
        description="Plays cobench run --distributed episodes back to back (the recorder on) "
        "on one bus, with a rosbridge gateway and a client (--browser: Chromium) connected "
        "throughout, killing one of the episode's nodes every --chaos-every seconds on "
        "average. Checks after each episode that it is the embedded one byte for byte, that "
        "its recording replays and that the client heard it; reports the memory and file "
        "descriptor growth of the soak and the gateway after warm-up. Exit 0 when nothing "
        f"failed, memory grew under {MAX_RSS_GROWTH:.0%} and no descriptor leaked; else 1 "
        "(also with fewer than 10 episodes: too few to measure growth).",
    )
    length = soak.add_mutually_exclusive_group(required=True)
    length.add_argument("--hours", type=float, help="how long")
    length.add_argument("--minutes", type=float, help="how long")
    soak.add_argument("--scenario", default="fig5", help="every episode's scenario (fig5)")
    soak.add_argument("--seeds", type=int, default=3, help="episodes cycle over this many seeds")
    soak.add_argument(
        "--chaos-every",
        type=float,
        default=120.0,
        metavar="SECONDS",
        help="mean seconds between two kills (default 120; 0: no kills)",
    )
    soak.add_argument("--seed", type=int, default=0, help="the chaos schedule's seed")
    soak.add_argument(
        "--browser", action="store_true", help="connect Debian's Chromium (Playwright)"
    )
    soak.add_argument("--json", action="store_true", help="print the report as JSON")
    soak.add_argument("--verbose", action="store_true", help="echo the nodes' log lines")
    soak.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """``cobench soak``."""
    from cobench.apps.soak import ChaosParams, SoakOptions, run_soak
    from cobench.runtime.signals import stop_on_signals

    seconds = args.hours * 3600.0 if args.hours is not None else args.minutes * 60.0
    try:
        every = math.inf if args.chaos_every == 0 else args.chaos_every
        options = SoakOptions(
            seconds=seconds,
            scenario=args.scenario,
            seeds=args.seeds,
            chaos=ChaosParams(every=every),
            seed=args.seed,
            browser=args.browser,
        )
    except ValueError as error:
        print(f"cobench soak: {error}", file=sys.stderr)
        return 2
    stop = threading.Event()
    with stop_on_signals(also=stop.set):
        try:
            report = run_soak(options, verbose=args.verbose, stop=stop)
        except RuntimeError as error:
            print(f"cobench soak: {error}", file=sys.stderr)
            return 2
    summary = report.to_dict()
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(_text(summary))
    grown = summary["growth"].values()
    healthy = all(g["rss_growth"] < MAX_RSS_GROWTH and g["fd_growth"] <= 0 for g in grown)
    failed = summary["lost"] or summary["unreplayable"] or summary["unheard"]
    return 0 if healthy and not failed and summary["growth"] else 1


def _text(summary: dict[str, object]) -> str:
    lines = [
        f"soak: {summary['episodes']} episodes in {summary['seconds']} s, "
        f"{summary['kills']} nodes killed ({summary['restarts']} restarts)",
        f"  lost (not the embedded episode): {summary['lost']}; recordings that do not "
        f"replay: {summary['unreplayable']}; episodes the {summary['client']} client did not "
        f"hear: {summary['unheard']}",
    ]
    growth = summary["growth"]
    assert isinstance(growth, dict)
    for name, g in growth.items():
        lines.append(
            f"  {name}: rss {g['rss_after_warmup'] / 2**20:.1f} -> {g['rss_at_end'] / 2**20:.1f} "
            f"MiB after warm-up ({g['rss_growth']:+.1%}, {g['rss_growth_per_hour']:+.1%}/h); "
            f"open fds {g['fds_after_warmup']} -> {g['fds_at_end']}"
        )
    if not growth:
        lines.append("  (too few episodes to measure growth: at least 10 are needed)")
    return "\n".join(lines)
