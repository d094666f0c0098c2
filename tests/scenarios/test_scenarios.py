"""The paper's figures, end to end on the simulated workbench, against simulated people who see
only what a person at the table sees.

Each test runs whole episodes: MuJoCo, the task tree manager on the in-process bus, the
simulated person and the cooperative executive. The claims are over populations: 20 seeds a
figure, each with its own person (intent and motor traits drawn per episode) and its own
table (``Variation.sample``), with tolerances, never one tuned seed.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cobench.apps.cli.parser import main as cobench
from cobench.scenarios import (
    Policy,
    ScenarioConfig,
    ScenarioResult,
    Variation,
    run_scenario,
)
from cobench.scenarios.robot import task_plans

pytestmark = pytest.mark.slow

POPULATION = tuple(range(300, 320))
"""Seeds of the population runs (no other test uses them)."""

Event = Mapping[str, Any]


def episode(scenario: str, seed: int, **options: Any) -> ScenarioResult:
    variation = Variation.sample(np.random.default_rng([seed, 0]))
    return run_scenario(ScenarioConfig(scenario, seed=seed, variation=variation, **options))


@cache
def population(scenario: str) -> tuple[ScenarioResult, ...]:
    return tuple(episode(scenario, seed) for seed in POPULATION)


def of(result: ScenarioResult, kind: str, agent: str | None = None) -> list[Event]:
    return [
        e for e in result.events if e["type"] == kind and (agent is None or e["agent"] == agent)
    ]


def robot_starts(result: ScenarioResult) -> list[str]:
    return [e["node"] for e in of(result, "skill_start", "robot")]


def completion_rate(results: Sequence[ScenarioResult]) -> float:
    return sum(r.completed for r in results) / len(results)


# -- fig4: the student -------------------------------------------------------------------


def test_fig4_instructors_lead_in_orders_of_their_own_and_most_episodes_complete() -> None:
    results = population("fig4")
    orders = {tuple(of(r, "intent", "human")[0]["order"]) for r in results}
    assert len(orders) >= 3, "the instructors' orders are drawn, not one script"
    assert completion_rate(results) >= 0.9


def test_fig4_the_student_does_nothing_until_the_instructor_gestures() -> None:
    for result in population("fig4"):
        first_gesture = of(result, "gesture", "human")[0]["t"]
        robot = [e for e in result.events if e["agent"] == "robot" and e["type"] == "skill_start"]
        assert robot, "the student acted at some point"
        assert robot[0]["t"] > first_gesture


def test_fig4_the_steps_executed_are_the_steps_the_instructor_meant() -> None:
    followed = started = 0
    for result in population("fig4"):
        for start in of(result, "skill_start", "robot"):
            meant = [g for g in of(result, "gesture", "human") if g["t"] <= start["t"]]
            started += 1
            followed += bool(meant) and meant[-1]["node"] == start["node"]
    assert started >= 100
    assert followed / started >= 0.9


def test_fig4_a_completed_episode_learns_the_instructors_order() -> None:
    matched = completed = 0
    for result in population("fig4"):
        if not result.completed:
            continue
        completed += 1
        order = of(result, "intent", "human")[0]["order"]
        matched += list(result.learned_order) == order
        assert of(result, "complete")[-1]["node"] == "build"
        assert result.to_dict()["learned_order"] == list(result.learned_order)
    assert matched >= 0.9 * completed


# -- fig5: peers ---------------------------------------------------------------------------


def test_fig5_partners_finish_the_structure_with_the_robot() -> None:
    results = population("fig5")
    assert completion_rate(results) >= 0.9
    preferred = {of(r, "intent", "human")[0]["node"] for r in results}
    assert preferred == {"join_bases", "place_top"}, "the partner's role is drawn"
    for result in results:
        if result.completed:
            human = {e["node"] for e in of(result, "skill_done", "human")}
            robot = {e["node"] for e in of(result, "skill_done", "robot")}
            assert not human & robot
            assert len(human | robot) == 6, "every step done once, by one of the two"
            assert result.metrics.conflicts <= 1


def held_by_robot(result: ScenarioResult, role: str, t: float) -> bool:
    """Whether the robot held ``role`` at ``t``, from its claims and releases."""
    held = False
    for e in result.events:
        if e["t"] > t:
            break
        if e["agent"] == "robot" and e["node"] == role and e["type"] in ("claim", "release"):
            held = e["type"] == "claim"
    return held


def test_fig5_the_robot_leaves_the_role_the_partner_goes_for() -> None:
    contested = left = 0
    for result in population("fig5"):
        intents = of(result, "intent", "human")
        for k, intent in enumerate(intents):
            role, t = intent["node"], intent["t"]
            after = intents[k + 1] if k + 1 < len(intents) else None
            if after is not None and after["why"] in ("saw the arm going for it", "changed mind"):
                continue  # the partner turned away of their own accord
            if not held_by_robot(result, role, t):
                continue
            contested += 1
            until = after["t"] if after is not None else float("inf")
            left += any(
                e["node"] == role and t <= e["t"] <= until for e in of(result, "release", "robot")
            )
    assert contested >= 2, "some partners go for the role the robot is on"
    assert left >= 0.9 * contested


def test_a_stale_hand_stream_pauses_the_peer_robot_within_200_ms() -> None:
    result = episode("fig5", 0, hand_dropout=(1.8, 1.0))
    (stale,) = of(result, "stale", "robot")
    assert 1.8 <= stale["t"] <= 1.8 + 0.2 + 0.05
    fresh = of(result, "fresh", "robot")
    assert fresh
    assert fresh[0]["t"] >= 2.8
    assert not [
        e
        for e in result.events
        if e["agent"] == "robot"
        and stale["t"] < e["t"] < fresh[0]["t"]
        and e["type"] in ("claim", "skill_start", "abort")
    ], "no decision is acted on while the hand stream is stale"


# -- fig6: the instructor ------------------------------------------------------------------


def test_fig6_it_teaches_the_paper_order_and_students_learn_it() -> None:
    results = population("fig6")
    assert completion_rate(results) >= 0.9
    for result in results:
        lessons = [e["node"] for e in of(result, "lesson", "robot")]
        paper = ["locate_blue", "push_blue", "pickup_red", "place_red"]
        assert lessons == paper[: len(lessons)]
        if result.completed:
            completes = [e["node"] for e in of(result, "complete", "robot")]
            assert completes == paper


def test_fig6_the_rounds_to_take_up_vary_with_the_learner() -> None:
    rounds: dict[str, set[int]] = {}
    for result in population("fig6"):
        for e in of(result, "complete", "robot"):
            rounds.setdefault(e["node"], set()).add(e["rounds"])
    assert sum(len(seen) for seen in rounds.values()) >= 6, rounds
    assert any(len(seen) >= 2 for seen in rounds.values()), rounds


def test_fig6_a_lesson_is_done_only_after_the_student_took_it_up() -> None:
    taken = triggered = 0
    for result in population("fig6"):
        for complete in of(result, "complete", "robot"):
            node = complete["node"]
            takes = [e for e in of(result, "take_up", "human") if e["node"] == node]
            triggers = [e for e in of(result, "trigger", "robot") if e["node"] == node]
            assert takes, f"{node} completed without the student taking it up"
            assert triggers, f"{node} completed without a trigger"
            assert takes[0]["t"] <= triggers[0]["t"] <= complete["t"]
            later = [e for e in of(result, "stage", "robot") if e["t"] > complete["t"]]
            assert all(e["node"] != node for e in later), "a lesson done is not shown again"
        for take in of(result, "take_up", "human"):
            taken += 1
            triggered += any(
                e["node"] == take["node"] and take["t"] <= e["t"] <= take["t"] + 5.0
                for e in of(result, "trigger", "robot")
            )
    assert taken >= 60
    assert triggered >= 0.9 * taken, "the robot sees a student at the lesson's objects"


def test_fig6_stages_grow_by_one_keyframe_never_reach_the_goal_and_come_back() -> None:
    plans = task_plans()
    result = population("fig6")[0]
    for node in ("locate_blue", "push_blue", "pickup_red", "place_red"):
        skill = plans[node].skill
        stages = [e for e in of(result, "stage", "robot") if e["node"] == node]
        assert stages, f"{node} was demonstrated"
        reachable = [sid for sid in skill.path() if not skill.is_goal(sid)]
        for k, stage in enumerate(stages, start=1):
            played = stage["keyframes"]
            assert stage["round"] == k
            forward = played[: len(played) // 2 + 1]
            assert played == forward + forward[-2::-1], "forward, then back to the start"
            assert forward == reachable[: min(k, len(reachable))], "one more keyframe a round"
            assert not any(skill.is_goal(sid) for sid in played), "never a goal state"


def test_fig6_teaches_the_order_a_student_run_learned(tmp_path: Path, capsys: Any) -> None:
    saved = tmp_path / "ordering.json"
    assert cobench(["run", "fig4", "--seed", "1", "--json", "--save-order", str(saved)]) == 0
    learned = json.loads(capsys.readouterr().out)["learned_order"]
    kept = json.loads(saved.read_text())
    assert kept["order"] == learned
    assert kept["task"] == "construction"
    code = cobench(
        ["run", "fig6", "--seed", "1", "--json", "--order", "learned", "--order-file", str(saved)]
    )
    assert code == 0
    taught = [
        e["node"] for e in json.loads(capsys.readouterr().out)["events"] if e["type"] == "lesson"
    ]
    assert taught == [node for node in learned if not node.startswith("rest")][: len(taught)]
    assert taught, "it taught"


# -- the JSON, determinism, bad input -----------------------------------------------------


def test_cobench_run_prints_one_json_object_with_the_documented_fields(capsys: Any) -> None:
    assert cobench(["run", "fig5", "--seed", "2", "--json"]) == 0
    out = capsys.readouterr().out
    data = json.loads(out)
    assert out.count("\n") == 1
    for key in (
        "scenario",
        "mode",
        "seed",
        "completed",
        "sim_time",
        "min_separation",
        "events",
        "stop_reason",
    ):
        assert key in data
    assert (data["scenario"], data["mode"], data["seed"]) == ("fig5", "peer", 2)
    assert data["completed"] is True
    assert data["stop_reason"] is None
    times = [e["t"] for e in data["events"]]
    assert times == sorted(times)
    for event in data["events"]:
        assert {"t", "agent", "type", "node"} <= set(event)
    kinds = {e["type"] for e in data["events"]}
    assert {"claim", "skill_start", "skill_done", "intent"} <= kinds


def test_the_same_seed_gives_the_same_episode() -> None:
    first = episode("fig5", 4).to_dict()
    second = episode("fig5", 4).to_dict()
    assert first == second
    other = episode("fig5", 5).to_dict()
    assert other["events"] != first["events"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "fig7"], "invalid choice"),
        (["run", "fig4", "--order", "locate_blue"], "--order applies to fig6"),
        (["run", "fig6", "--order", "locate_blue,bake_cake"], "bake_cake"),
        (
            ["run", "fig6", "--order", "learned", "--order-file", "/nonexistent/o.json"],
            "no learned",
        ),
        (["run", "fig5", "--seed", "-1"], "seed must be an int >= 0"),
    ],
)
def test_bad_arguments_are_refused_with_a_message(
    argv: Sequence[str], message: str, capsys: Any
) -> None:
    try:
        code = cobench(list(argv))
    except SystemExit as exit_:
        code = int(exit_.code or 0)
    assert code == 2
    assert message in capsys.readouterr().err


def test_the_random_baseline_runs_roles_without_social_force() -> None:
    results = [episode("fig5", seed, policy=Policy.RANDOM) for seed in POPULATION[:5]]
    for result in results:
        assert not of(result, "abort", "robot"), "no force, so nothing to yield to"
        assert not of(result, "halt", "robot")
    assert completion_rate(results) >= 0.8
