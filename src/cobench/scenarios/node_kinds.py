"""The ``sim`` and ``executive`` kinds of ``cobench node``: their arguments and options, cheaply.

Every ``cobench node`` process builds the whole parser, so this module imports nothing heavy
(no simulator, no planner): the handlers load
:mod:`cobench.scenarios.distributed` only when one of these two kinds runs.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cobench.runtime.nodes.serve import BusOptions
from cobench.scenarios.config import SCENARIOS, Policy


@dataclass(frozen=True, slots=True)
class EpisodeOptions:
    """The episode a ``sim`` and its ``executive`` node play, as their arguments give it
    (checked when the node starts: ``cobench.scenarios.distributed.arguments.config_of``).

    Attributes:
        scenario: which figure (a name of ``SCENARIOS``).
        seed: the episode's seed.
        policy: who decides (a ``Policy`` value).
        max_time: simulated seconds.
        order: fig6: the skill node ids to teach, comma-separated (None: the tree's order).
    """

    scenario: str
    seed: int
    policy: str
    max_time: float
    order: str | None


@dataclass(frozen=True, slots=True)
class SimNodeOptions:
    """The ``sim`` node: the workbench and the scripted human of an episode; the clock.

    Attributes:
        episode: what it plays.
        result: where to write the episode's JSON (None: nowhere).
        journal: the episode's journal, replayed by a sim node started again on it.
        wait_for_recorder: before the first tick, also wait for ``cobench record``.
        bus: where it joins the bus.
    """

    episode: EpisodeOptions
    result: Path | None
    journal: Path | None
    wait_for_recorder: bool
    bus: BusOptions


@dataclass(frozen=True, slots=True)
class ExecutiveNodeOptions:
    """The ``executive`` node: the robot's executive of an episode, stepped by ``sim``.

    Attributes:
        episode: what it plays (the sim node's).
        bus: where it joins the bus.
    """

    episode: EpisodeOptions
    bus: BusOptions


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The episode's options, shared by the ``sim`` and ``executive`` nodes."""
    parser.add_argument("scenario", choices=tuple(SCENARIOS), help="which figure")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episode (default 0)")
    parser.add_argument(
        "--policy", choices=[p.value for p in Policy], default="social", help="who decides"
    )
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


def episode_options(args: argparse.Namespace) -> EpisodeOptions:
    """The episode of :func:`add_scenario_arguments`'s arguments."""
    return EpisodeOptions(
        scenario=args.scenario,
        seed=args.seed,
        policy=args.policy,
        max_time=args.max_time,
        order=args.order,
    )


def _bus_options(args: argparse.Namespace) -> BusOptions:
    return BusOptions(listen=tuple(args.listen), connect=tuple(args.connect), token=args.token)


def _run_sim_node(args: argparse.Namespace) -> int:
    from cobench.scenarios.distributed.sim_node import run_sim_node

    options = SimNodeOptions(
        episode=episode_options(args),
        result=args.result,
        journal=args.journal,
        wait_for_recorder=args.wait_for_recorder,
        bus=_bus_options(args),
    )
    return run_sim_node(options)


def _run_executive_node(args: argparse.Namespace) -> int:
    from cobench.scenarios.distributed.executive_node import run_executive_node

    return run_executive_node(ExecutiveNodeOptions(episode_options(args), _bus_options(args)))
