"""The intent policy end to end: peer episodes where the robot is told the probability that
the partner heads for each role, from what it perceives only; its beliefs are scored against
the partner's true role."""

from __future__ import annotations

import ast
import inspect

import pytest

import cobench.scenarios.intent as intent_module
from cobench.apps.experiments.runner import episode_config
from cobench.apps.experiments.studies import STUDIES, Cell
from cobench.planning import Mode
from cobench.scenarios import ScenarioConfig, run_scenario
from cobench.scenarios.config import Policy, ScenarioResult, extensions_of, policies_of

UNIFORM_BRIER = 2 / 3
"""The Brier score of a belief that never learns (uniform over two roles and none)."""


@pytest.fixture(scope="module")
def episodes() -> list[ScenarioResult]:
    return [
        run_scenario(episode_config(Cell(Mode.PEER, Policy.INTENT), e, 500, "model"))
        for e in range(6)
    ]


def test_the_robot_s_beliefs_beat_a_uniform_guess_over_a_population(
    episodes: list[ScenarioResult],
) -> None:
    briers = [r.intent["brier"] for r in episodes]
    assert all(b is not None for b in briers)
    assert sum(briers) / len(briers) < 0.75 * UNIFORM_BRIER
    assert sum(r.completed for r in episodes) >= 5


def test_each_episode_reports_a_reliability_table(episodes: list[ScenarioResult]) -> None:
    for result in episodes:
        bins = result.intent["bins"]
        assert bins
        assert all(0 <= b["predicted"] <= 1 and 0 <= b["observed"] <= 1 for b in bins)
        assert all(b["low"] <= b["predicted"] <= b["high"] for b in bins)
        assert result.to_dict()["intent"]["brier"] == result.intent["brier"]


def test_other_policies_report_no_intent() -> None:
    result = run_scenario(ScenarioConfig("fig5", seed=0))
    assert result.intent == {}
    assert "intent" not in result.to_dict()


def test_the_intent_input_reads_nothing_of_the_person() -> None:
    tree = ast.parse(inspect.getsource(intent_module))
    imported = {
        node.module or "" for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
    } | {
        alias.name
        for node in ast.walk(tree)
        if isinstance(node, ast.Import)
        for alias in node.names
    }
    assert not any(name.startswith("cobench.scenarios.people") for name in imported)
    assert "human" not in inspect.getsource(intent_module.IntentInput)


def test_the_intent_policy_is_beyond_the_baselines_and_peer_only() -> None:
    assert Policy.INTENT not in policies_of(Mode.PEER)
    assert extensions_of(Mode.PEER) == (Policy.INTENT,)
    assert {cell.policy for cell in STUDIES["intent"].cells} >= {Policy.SOCIAL, Policy.INTENT}
    with pytest.raises(ValueError, match="peer"):
        ScenarioConfig("fig4", policy=Policy.INTENT)
    with pytest.raises(ValueError, match="not one of"):
        Cell(Mode.STUDENT, Policy.INTENT)
