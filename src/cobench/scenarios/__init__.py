"""The scenario suite: the paper's figures as episodes on the simulated workbench.

``run_scenario(ScenarioConfig("fig5", seed=3))`` plays one episode: the simulated workbench,
the task tree manager on an in-process bus, a simulated person who sees only what a person
at the table sees, and the robot's cooperative executive with the planner in the scenario's
mode. It returns a
:class:`ScenarioResult` whose ``to_dict()`` is what ``cobench run fig5 --seed 3 --json``
prints.

The parts: ``registry`` (every scenario by name), ``hooks`` and ``figures`` (what each
scenario does), ``episode`` (the one loop that calls the hooks), ``people`` (simulated
people who see only what a person sees), ``sight`` and ``hand_body`` (their eyes and their
hand on the simulator), ``robot`` (the scenario robot's executive), ``config`` (what an
episode is asked and what it reports), ``distributed`` (the same episode with every part
its own process, in lockstep), ``realtime`` (the same episode paced to the wall clock, for
the demo),
``ordering``, ``hand_paths`` and ``scripted_build`` (scripted inputs for demos and tests).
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
from cobench.scenarios.registry import REGISTRY, ScenarioSpec, register, scenario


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
    "REGISTRY",
    "SCENARIOS",
    "EpisodeMetrics",
    "Policy",
    "ScenarioConfig",
    "ScenarioResult",
    "ScenarioSpec",
    "Variation",
    "register",
    "run_scenario",
    "scenario",
]
