"""The ``sim`` and ``executive`` kinds of ``cobench node``: their arguments, cheaply.

Every ``cobench node`` process builds the whole parser, so this module imports nothing heavy
(no simulator, no planner): the handlers load
:mod:`cobench.scenarios.distributed` only when one of these two kinds runs.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

SCENARIO_NAMES = ("fig4", "fig5", "fig6")
"""``cobench.scenarios.config.SCENARIOS``, without importing it (a test checks)."""

POLICY_NAMES = ("social", "random", "lead2")
"""The values of ``cobench.scenarios.config.Policy`` (a test checks)."""


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The episode's options, shared by the ``sim`` and ``executive`` nodes."""
    parser.add_argument("scenario", choices=SCENARIO_NAMES, help="which figure")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episode (default 0)")
    parser.add_argument("--policy", choices=POLICY_NAMES, default="social", help="who decides")
    parser.add_argument("--max-time", type=float, default=120.0, help="simulated seconds")
    parser.add_argument("--order", help="fig6: skill node ids to teach, comma-separated")


def add_node_kinds(kinds: Any, bus_arguments: Callable[[argparse.ArgumentParser], None]) -> None:
    """Add ``sim`` and ``executive`` to the ``cobench node`` kinds."""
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
    sim.set_defaults(handler=_run_sim_node)

    executive = kinds.add_parser(
        "executive",
        help="the robot's cooperative executive of a scenario, stepped by the sim node",
        description="Serves /executive/robot/tick: the robot's planner and executive, "
        "driving the sim node's arms and the task tree, on the social force node's estimate "
        "for each tick. Takes the sim node's scenario arguments.",
    )
    add_scenario_arguments(executive)
    bus_arguments(executive)
    executive.set_defaults(handler=_run_executive_node)


def _run_sim_node(args: argparse.Namespace) -> int:
    from cobench.scenarios.distributed import run_sim_node

    return run_sim_node(args)


def _run_executive_node(args: argparse.Namespace) -> int:
    from cobench.scenarios.distributed import run_executive_node

    return run_executive_node(args)
