"""The scenario's configuration as the distributed run's command lines carry it, and the
run's constants."""

from __future__ import annotations

from typing import Any

from cobench.scenarios.baselines import runs_on_its_own
from cobench.scenarios.config import Policy, ScenarioConfig
from cobench.scenarios.node_kinds import EpisodeOptions

HUMAN = "human"

STARTUP = 60.0
"""Seconds the simulator waits for the other nodes to come up."""

SIM_RESTARTS = 3
"""Crashes of the sim node a distributed run comes back from; one more ends it (a crash that
comes back every time, in the replay, would otherwise hold the run open for ever)."""


# -- the scenario's configuration on a command line --------------------------------------------


def scenario_arguments(config: ScenarioConfig) -> list[str]:
    """The command-line form of ``config`` (its variation and dropout must be the defaults)."""
    if (
        config.hand_dropout is not None
        or config.variation.to_dict() != type(config.variation)().to_dict()
        or config.reading != type(config.reading)()
        or config.hand != "model"
    ):
        raise ValueError(
            "a distributed run plays the nominal human, the default force reading and the "
            "hand model: no variation, no dropout, no other reading, no tracker"
        )
    if not runs_on_its_own(config):
        raise ValueError(
            f"a distributed run's robot reads only the bus: the {config.policy.value!r} policy "
            f"in {config.mode.value} mode is worked out from the episode's own state; run it "
            "embedded (without --distributed)"
        )
    args = [config.scenario, "--seed", str(config.seed), "--policy", config.policy.value]
    args += ["--max-time", repr(config.max_time)]
    if config.order is not None:
        args += ["--order", ",".join(config.order)]
    return args


def config_of(args: EpisodeOptions) -> ScenarioConfig:
    """The episode the arguments describe; ``ValueError`` if they are inconsistent."""
    order = None
    if args.order is not None:
        order = tuple(part.strip() for part in args.order.split(",") if part.strip())
    config = ScenarioConfig(
        args.scenario,
        seed=args.seed,
        policy=Policy(args.policy),
        order=order,
        max_time=args.max_time,
    )
    if config.policy is Policy.ROLES:
        raise ValueError(
            "the roles policy switches the executive's mode from the episode's own state: "
            "a node of its own cannot follow it; run the episode embedded"
        )
    return config


def summary(config: ScenarioConfig) -> dict[str, Any]:
    return {
        "scenario": config.scenario,
        "seed": config.seed,
        "policy": config.policy.value,
        "order": None if config.order is None else list(config.order),
        "max_time": config.max_time,
    }
