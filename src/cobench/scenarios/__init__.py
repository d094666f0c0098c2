"""The paper's figures as scenarios on the simulated workbench (issue 7).

``run_scenario(ScenarioConfig("fig5", seed=3))`` plays one episode: the simulated workbench,
the task tree manager on an in-process bus, a reactive scripted human, and the robot's
cooperative executive with the planner in the scenario's mode. It returns a
:class:`ScenarioResult` whose ``to_dict()`` is what ``cobench run fig5 --seed 3 --json``
prints.
"""

from cobench.scenarios.config import (
    CONFLICT_DISTANCE,
    MODE_SCENARIOS,
    SCENARIOS,
    EpisodeMetrics,
    Policy,
    ScenarioConfig,
    ScenarioResult,
    Variation,
)


def __getattr__(name: str) -> object:
    """``run_scenario`` loads the simulator, so only when asked for (``cobench --help`` and the
    experiment sweep's parent process do not need MuJoCo)."""
    if name == "run_scenario":
        from cobench.scenarios.episode import run_scenario

        return run_scenario
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "CONFLICT_DISTANCE",
    "MODE_SCENARIOS",
    "SCENARIOS",
    "EpisodeMetrics",
    "Policy",
    "ScenarioConfig",
    "ScenarioResult",
    "Variation",
    "run_scenario",
]
