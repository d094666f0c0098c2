"""The intent policy end to end: peer episodes where the robot is told the probability that
the partner heads for each role, and student episodes where it is told which ready step the
instructor points at, from what it perceives only; its beliefs are scored against the
person's true goal."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest

import cobench.scenarios.intent as intent_module
from cobench.apps.experiments.runner import episode_config
from cobench.apps.experiments.studies import STUDIES, Cell
from cobench.planning import Mode
from cobench.planning.intent import NO_GOAL
from cobench.scenarios import ScenarioConfig, run_scenario
from cobench.scenarios.config import Policy, ScenarioResult, extensions_of, policies_of
from cobench.scenarios.episode import Episode
from cobench.scenarios.intent import ACT_PROBABILITY, IntentInput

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


@pytest.fixture(scope="module")
def student_episodes() -> list[ScenarioResult]:
    return [
        run_scenario(episode_config(Cell(Mode.STUDENT, Policy.INTENT), e, 500, "model"))
        for e in range(6)
    ]


def test_a_student_told_the_instructor_s_intent_follows_it_over_a_population(
    student_episodes: list[ScenarioResult],
) -> None:
    assert sum(r.completed for r in student_episodes) >= 5
    followed = [r.metrics.followed_intent for r in student_episodes]
    assert all(f is not None for f in followed)
    assert sum(followed) / len(followed) >= 0.8
    briers = [r.intent["brier"] for r in student_episodes]
    assert all(b is not None for b in briers)
    assert sum(briers) / len(briers) < 0.75 * UNIFORM_BRIER


def test_a_student_starts_a_step_only_once_it_is_likely_meant(tmp_path: Path) -> None:
    config = episode_config(Cell(Mode.STUDENT, Policy.INTENT), 0, 510, "model")
    episode = Episode(config, tmp_path / "tree.taskdb")
    try:
        result = episode.run()
        cue = episode.robot_input
        assert isinstance(cue, IntentInput)
        starts = [e for e in result.events if e["agent"] == "robot" and e["type"] == "skill_start"]
        assert len(starts) >= 4
        for start in starts:
            # the decision that started it was made on a belief of the last second
            recent = [b for t, b in cue.beliefs if start["t"] - 1.0 <= t <= start["t"] + 1e-9]
            assert any(b.of(start["node"]) >= ACT_PROBABILITY for b in recent), start
            # the hypotheses are the steps that could start, never a role
            assert all(set(b.probabilities) <= {*episode.plans, NO_GOAL} for b in recent)
    finally:
        episode.close()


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


def test_the_intent_policy_is_beyond_the_baselines_in_peer_and_student_mode() -> None:
    for mode in (Mode.PEER, Mode.STUDENT):
        assert Policy.INTENT not in policies_of(mode)
        assert extensions_of(mode) == (Policy.INTENT, Policy.ROLES)
    cells = {(cell.mode, cell.policy) for cell in STUDIES["intent"].cells}
    assert {(Mode.PEER, Policy.INTENT), (Mode.STUDENT, Policy.INTENT)} <= cells
    assert {(Mode.PEER, Policy.SOCIAL), (Mode.STUDENT, Policy.SOCIAL)} <= cells
    with pytest.raises(ValueError, match="peer"):
        ScenarioConfig("fig6", policy=Policy.INTENT)
    with pytest.raises(ValueError, match="not one of"):
        Cell(Mode.INSTRUCTOR, Policy.INTENT)
