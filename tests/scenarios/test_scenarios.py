"""The paper's figures, end to end on the simulated workbench.

Each test runs whole episodes: MuJoCo, the task tree manager on the in-process bus, the
scripted human and the cooperative executive. Several seeds each, with the episode's human
and blocks varied (``Variation.sample``) as in the experiments.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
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

SEEDS = (0, 1, 2)

Event = Mapping[str, Any]


def episode(scenario: str, seed: int, **options: Any) -> ScenarioResult:
    variation = Variation.sample(np.random.default_rng([seed, 0]))
    return run_scenario(ScenarioConfig(scenario, seed=seed, variation=variation, **options))


def of(result: ScenarioResult, kind: str, agent: str | None = None) -> list[Event]:
    return [
        e for e in result.events if e["type"] == kind and (agent is None or e["agent"] == agent)
    ]


def robot_starts(result: ScenarioResult) -> list[str]:
    return [e["node"] for e in of(result, "skill_start", "robot")]


@pytest.fixture(scope="module", params=SEEDS)
def fig4(request: pytest.FixtureRequest) -> ScenarioResult:
    return episode("fig4", request.param)


@pytest.fixture(scope="module", params=SEEDS)
def fig5(request: pytest.FixtureRequest) -> ScenarioResult:
    return episode("fig5", request.param)


@pytest.fixture(scope="module", params=SEEDS)
def fig6(request: pytest.FixtureRequest) -> ScenarioResult:
    return episode("fig6", request.param)


# -- fig4: the student ---------------------------------------------------------------------


def test_fig4_the_student_does_nothing_until_the_instructor_gestures(
    fig4: ScenarioResult,
) -> None:
    first_gesture = of(fig4, "gesture", "human")[0]["t"]
    robot = [
        e for e in fig4.events if e["agent"] == "robot" and e["type"] in ("claim", "skill_start")
    ]
    assert robot, "the student acted at some point"
    assert robot[0]["t"] > first_gesture


def test_fig4_each_skill_follows_the_gesture_at_its_region(fig4: ScenarioResult) -> None:
    gestured = [e["node"] for e in of(fig4, "gesture", "human")]
    # the instructor repeats a gesture until the robot takes it up: the distinct sequence
    # of gestured regions is the sequence of skills the robot runs
    lessons = [node for k, node in enumerate(gestured) if k == 0 or gestured[k - 1] != node]
    assert robot_starts(fig4) == lessons
    paper = ["locate_blue", "push_blue", "pickup_red", "place_red"]
    assert [n for n in robot_starts(fig4) if not n.startswith("rest")] == paper
    for start in of(fig4, "skill_start", "robot"):
        before = [g for g in of(fig4, "gesture", "human") if g["t"] <= start["t"]]
        assert before[-1]["node"] == start["node"], "it runs what it was last shown"


def test_fig4_the_task_completes_and_the_order_is_learned(fig4: ScenarioResult) -> None:
    assert fig4.completed
    assert of(fig4, "complete")[-1]["node"] == "build"
    assert list(fig4.learned_order) == robot_starts(fig4)
    assert fig4.to_dict()["learned_order"] == list(fig4.learned_order)


# -- fig5: peers -----------------------------------------------------------------------------


def test_fig5_the_robot_starts_locate_blue_then_yields_it(fig5: ScenarioResult) -> None:
    assert robot_starts(fig5)[0] == "locate_blue"
    (abort,) = of(fig5, "abort", "robot")
    assert abort["node"] == "locate_blue"
    intrusions = [e for e in of(fig5, "intrusion", "human") if e["node"] == "locate_blue"]
    assert intrusions, "the human reached into the region of locate_blue"
    assert abort["t"] <= intrusions[0]["t"] + 0.15, "aborted within 0.15 s of the intrusion"


def test_fig5_it_releases_the_join_and_takes_the_top_piece(fig5: ScenarioResult) -> None:
    abort_t = of(fig5, "abort", "robot")[0]["t"]
    after = [
        (e["type"], e["node"])
        for e in fig5.events
        if e["agent"] == "robot" and e["t"] >= abort_t and e["type"] in ("release", "claim")
    ]
    assert after[:2] == [("release", "join_bases"), ("claim", "place_top")]
    human_claims = [e["node"] for e in of(fig5, "claim", "human")]
    assert human_claims == ["join_bases"], "the human takes the role the robot let go"


def test_fig5_the_two_finish_in_parallel_and_never_too_close(fig5: ScenarioResult) -> None:
    assert fig5.completed
    human_done = {e["node"] for e in of(fig5, "skill_done", "human")}
    robot_done = {e["node"] for e in of(fig5, "skill_done", "robot")}
    assert human_done == {"locate_blue", "push_blue", "rest_join"}
    assert robot_done == {"pickup_red", "place_red", "rest_place"}
    pickup = of(fig5, "skill_done", "robot")[0]
    assert pickup["node"] == "pickup_red"
    assert pickup["t"] < max(e["t"] for e in of(fig5, "skill_done", "human")), (
        "the robot picked the red piece up while the human was still joining the bases"
    )
    assert fig5.min_separation >= 0.05
    assert fig5.metrics.conflicts == 0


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


# -- fig6: the instructor -------------------------------------------------------------------


def test_fig6_it_teaches_the_skills_in_the_paper_order(fig6: ScenarioResult) -> None:
    lessons = [e["node"] for e in of(fig6, "lesson", "robot")]
    assert lessons == ["locate_blue", "push_blue", "pickup_red", "place_red"]
    completes = [e["node"] for e in of(fig6, "complete", "robot")]
    assert completes == lessons
    assert fig6.completed


def test_fig6_stages_grow_by_one_keyframe_never_reach_the_goal_and_come_back(
    fig6: ScenarioResult,
) -> None:
    plans = task_plans()
    for node in ("locate_blue", "push_blue", "pickup_red", "place_red"):
        skill = plans[node].skill
        stages = [e for e in of(fig6, "stage", "robot") if e["node"] == node]
        assert stages, f"{node} was demonstrated"
        path = skill.path()
        reachable = [sid for sid in path if not skill.is_goal(sid)]
        for k, stage in enumerate(stages, start=1):
            played = stage["keyframes"]
            assert stage["round"] == k
            forward = played[: len(played) // 2 + 1]
            assert played == forward + forward[-2::-1], "forward, then back to the start"
            assert forward == reachable[: min(k, len(reachable))], "one more keyframe a round"
            assert not any(skill.is_goal(sid) for sid in played), "never a goal state"


def test_fig6_taking_a_skill_up_triggers_it_and_moves_the_lesson_on(
    fig6: ScenarioResult,
) -> None:
    for take_up in of(fig6, "take_up", "human"):
        node = take_up["node"]
        (trigger,) = [e for e in of(fig6, "trigger", "robot") if e["node"] == node]
        assert trigger["t"] >= take_up["t"]
        assert trigger["force"] >= 0.5
        later = [e for e in of(fig6, "stage", "robot") if e["t"] > trigger["t"]]
        assert all(e["node"] != node for e in later), "a skill taken up is not shown again"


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
    assert taught == [node for node in learned if not node.startswith("rest")]


# -- the JSON, determinism, bad input -----------------------------------------------------


def test_cobench_run_prints_one_json_object_with_the_documented_fields(capsys: Any) -> None:
    assert cobench(["run", "fig5", "--seed", "2", "--json"]) == 0
    out = capsys.readouterr().out
    data = json.loads(out)
    assert out.count("\n") == 1
    for key in ("scenario", "mode", "seed", "completed", "sim_time", "min_separation", "events"):
        assert key in data
    assert (data["scenario"], data["mode"], data["seed"]) == ("fig5", "peer", 2)
    assert data["completed"] is True
    assert data["min_separation"] >= 0.05
    times = [e["t"] for e in data["events"]]
    assert times == sorted(times)
    for event in data["events"]:
        assert {"t", "agent", "type", "node"} <= set(event)
    kinds = {e["type"] for e in data["events"]}
    assert {"claim", "release", "abort", "skill_start", "skill_done", "intrusion"} <= kinds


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
    result = episode("fig5", 0, policy=Policy.RANDOM)
    assert not of(result, "abort", "robot"), "no force, so nothing to yield to"
    # this seed's draw gives the robot the join; the human, refused it, takes the top
    # piece: picks red up and places it on the joined bases
    assert [e["node"] for e in of(result, "claim", "robot")] == ["join_bases"]
    assert [e["node"] for e in of(result, "claim", "human")] == ["place_top"]
    assert result.completed
