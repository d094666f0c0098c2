"""Learned tolerance end to end: the robot's encounters with a person read from what it
perceives, and sessions of fig5 episodes with one person whose thresholds the robot adapts
between episodes from them."""

from __future__ import annotations

import ast
import inspect
import tempfile
from pathlib import Path

import numpy as np
import pytest

import cobench.scenarios.tolerance_monitor as monitor_module
from cobench.planning.tolerance import (
    Outcome,
    ToleranceEstimate,
    ToleranceParams,
    adapted_thresholds,
)
from cobench.scenarios import ScenarioConfig
from cobench.scenarios.episode import Episode, motor_traits
from cobench.scenarios.people.probes import RoleSeeker, Target
from cobench.scenarios.sessions import play_session, session_person
from cobench.scenarios.tolerance_monitor import ToleranceMonitor

PRESSING = {Outcome.INTRUSION, Outcome.GAVE_WAY}


def encounters(target: Target, seed: int) -> list[Outcome]:
    """What the robot saw of a probe going for the block of its own role or the other's."""
    config = ScenarioConfig("fig5", seed=seed, max_time=25.0)
    seeker = RoleSeeker(motor_traits(config.variation), np.random.default_rng([seed, 1]), target)
    with tempfile.TemporaryDirectory() as folder:
        episode = Episode(config, Path(folder) / "tree.taskdb", human=seeker)
        try:
            monitor = ToleranceMonitor(episode)
            episode.run(after_step=monitor)
            monitor.finish()
        finally:
            episode.close()
    return [outcome for _, outcome in monitor.outcomes]


@pytest.fixture(scope="module")
def probes() -> dict[str, list[list[Outcome]]]:
    targets: tuple[Target, ...] = ("robot", "other")
    return {target: [encounters(target, seed) for seed in range(5)] for target in targets}


def test_people_who_go_for_the_robot_s_block_are_seen_pressing_on(
    probes: dict[str, list[list[Outcome]]],
) -> None:
    pressed = [any(o in PRESSING for o in seen) for seen in probes["robot"]]
    assert sum(pressed) >= 3, probes["robot"]


def test_people_who_go_for_the_other_block_are_never_seen_pressing_on(
    probes: dict[str, list[list[Outcome]]],
) -> None:
    assert not any(o in PRESSING for seen in probes["other"] for o in seen), probes["other"]


@pytest.fixture(scope="module")
def sessions() -> dict[bool, dict]:
    return {learned: play_session(0, 2, 3, learned) for learned in (False, True)}


def test_both_conditions_meet_the_same_person_and_the_first_episode_is_the_same(
    sessions: dict[bool, dict],
) -> None:
    fixed, learned = sessions[False], sessions[True]
    assert (
        fixed["person"]
        == learned["person"]
        == {
            "compliance": session_person(0, 2).compliance,
            "patience": session_person(0, 2).patience,
        }
    )
    assert fixed["episodes"][0] == learned["episodes"][0], "nothing is learned before it"
    seeds = [[e["result"]["seed"] for e in s["episodes"]] for s in (fixed, learned)]
    assert seeds[0] == seeds[1]


def test_the_learned_thresholds_follow_what_the_robot_saw(sessions: dict[bool, dict]) -> None:
    estimate, params = ToleranceEstimate(), ToleranceParams()
    for episode in sessions[True]["episodes"]:
        expected = adapted_thresholds(estimate, params).planner
        assert episode["abort_threshold"] == pytest.approx(expected.abort_threshold)
        assert episode["halt_threshold"] == pytest.approx(expected.halt_threshold)
        for seen in episode["encounters"]:
            estimate = estimate.after(Outcome(seen))
    for episode in sessions[False]["episodes"]:
        assert (episode["abort_threshold"], episode["halt_threshold"]) == (0.3, -0.5)


def test_the_monitor_reads_nothing_of_the_person() -> None:
    tree = ast.parse(inspect.getsource(monitor_module))
    imported = {node.module or "" for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert not any(name.startswith("cobench.scenarios.people") for name in imported)
    source = inspect.getsource(ToleranceMonitor)
    assert "human" not in source
    assert ".person" not in source
