"""A robot whose mode follows the person's role (the roles policy), end to end on the
simulator: in the roles scenario one person learns a step, teaches one and works alongside,
and the inferring robot follows them where the paper's fixed student cannot; in the paper's
own scenarios, where nobody changes role, it rarely switches; the tablet can set the mode."""

from __future__ import annotations

import ast
import functools
import inspect
from pathlib import Path

import pytest

import cobench.scenarios.role_monitor as monitor_module
from cobench.planning import Mode
from cobench.scenarios import ScenarioConfig, run_scenario
from cobench.scenarios.changing_roles import following
from cobench.scenarios.config import Policy, ScenarioResult
from cobench.scenarios.episode import Episode
from cobench.scenarios.role_monitor import pointable_steps

SEEDS = range(6)


@functools.cache
def played(scenario: str, seed: int, policy: Policy) -> ScenarioResult:
    return run_scenario(ScenarioConfig(scenario, seed=seed, policy=policy))


def _phase(event_t: float, phase: str) -> dict[str, object]:
    return {"t": event_t, "agent": "human", "type": "phase", "node": None, "phase": phase}


def _mode(event_t: float, mode: str) -> dict[str, object]:
    return {"t": event_t, "agent": "robot", "type": "mode", "node": None, "mode": mode}


def test_following_measures_each_phase_from_its_start() -> None:
    events = [
        _phase(0.0, "learn"),
        _mode(6.5, "instructor"),
        _phase(20.0, "teach"),
        _phase(30.0, "work"),
        _mode(31.0, "peer"),
        _phase(40.0, "finish"),
    ]
    found = following(events, Mode.STUDENT, end=50.0)
    assert [(p["phase"], p["followed"], p["latency"]) for p in found["phases"]] == [
        ("learn", True, 6.5),
        ("teach", False, None),  # the robot stayed an instructor while taught
        ("work", True, 1.0),
        ("finish", False, None),
    ]
    assert found["phases_counted"] == 3, "the fallback phase is not counted"
    assert found["phases_followed"] == 2
    assert found["mean_switch_latency"] == pytest.approx(3.75)
    already = following([_phase(0.0, "teach")], Mode.STUDENT, end=5.0)
    assert already["phases"][0]["latency"] == 0.0, "in the answering mode from the start"
    assert already["mean_switch_latency"] is None, "no switch was made"
    resumed = {**_phase(25.0, "work"), "resumed": True}
    events = [_phase(0.0, "learn"), _phase(10.0, "work"), _phase(20.0, "prompt"), resumed]
    events.insert(2, _mode(12.0, "peer"))
    found = following(events, Mode.INSTRUCTOR, end=30.0)
    assert [p["phase"] for p in found["phases"]] == ["learn", "work", "prompt", "work"]
    assert found["phases"][-1]["resumed"] is True
    assert (found["phases_counted"], found["phases_followed"]) == (2, 2)


@pytest.mark.slow
def test_the_inferring_robot_follows_a_person_who_changes_role() -> None:
    results = [played("roles", seed, Policy.ROLES) for seed in SEEDS]
    followed = sum(r.roles["phases_followed"] for r in results)
    counted = sum(r.roles["phases_counted"] for r in results)
    assert counted >= 3 * len(results) - 1, "nearly every person reaches all three phases"
    assert followed >= 0.8 * counted
    assert sum(r.completed for r in results) >= len(results) - 1
    for result in results:
        switches = [e for e in result.events if e["type"] == "mode"]
        assert switches, "a robot that starts a student must switch to teach the learner"
        assert switches[0]["mode"] == "instructor"
        assert all(e["source"] == "inferred" for e in switches)
        latencies = [p["latency"] for p in result.roles["phases"] if p["latency"] is not None]
        assert all(0 <= latency < 20 for latency in latencies)


@pytest.mark.slow
def test_a_robot_whose_mode_is_fixed_cannot_follow_and_finishes_later_or_not_at_all() -> None:
    fixed = [played("roles", seed, Policy.SOCIAL) for seed in SEEDS]
    inferred = [played("roles", seed, Policy.ROLES) for seed in SEEDS]
    for result in fixed:
        assert not [e for e in result.events if e["type"] == "mode"]
        wanted = {p["phase"]: p["followed"] for p in result.roles["phases"]}
        assert wanted["learn"] is False
        assert wanted.get("work", False) is False

    def time(r: ScenarioResult) -> float:
        return r.metrics.completion_time if r.completed else r.config.max_time

    assert sum(map(time, inferred)) < sum(map(time, fixed))


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["fig4", "fig5", "fig6"])
def test_where_nobody_changes_role_the_inference_rarely_switches(scenario: str) -> None:
    results = [played(scenario, seed, Policy.ROLES) for seed in SEEDS]
    switched = [r.config.seed for r in results if r.roles["switches"]]
    assert len(switched) <= 1, f"{scenario}: switched in episodes {switched}"


PERCEIVED = {"snapshot", "plans", "regions", "field", "robot", "spec", "events"}
"""What of an episode the robot perceives or owns: the task tree, its own plans and where
they work, the hand samples' social force, its own executive, the scenario's start, and the
log it writes its switches to."""


def test_the_monitor_reads_nothing_of_the_person() -> None:
    tree = ast.parse(inspect.getsource(monitor_module))
    imported = {node.module or "" for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert not any(name.startswith("cobench.scenarios.people") for name in imported)
    read = {
        node.attr
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute)
        and (
            (isinstance(node.value, ast.Name) and node.value.id == "episode")
            or (isinstance(node.value, ast.Attribute) and node.value.attr == "_episode")
        )
    }
    assert read, "the check must see the monitor's reads"
    assert read <= PERCEIVED, f"the monitor reads {sorted(read - PERCEIVED)} of the episode"


def test_only_steps_that_could_start_now_are_pointed_at() -> None:
    from cobench.tasks import load_task

    tree = load_task("construction")
    assert pointable_steps(tree.snapshot(), Mode.PEER) == ["locate_blue", "pickup_red"]
    tree.claim("join_bases", "robot")
    # place_red waits for push_blue: a hand sweeping over the bases points at nothing yet
    assert pointable_steps(tree.snapshot(), Mode.PEER) == ["pickup_red"]
    assert pointable_steps(tree.snapshot(), Mode.STUDENT) == ["locate_blue", "pickup_red"]
    tree.claim("place_top", "human")
    assert pointable_steps(tree.snapshot(), Mode.PEER) == []


def test_the_paper_planner_has_no_role_inference_and_refuses_a_mode_from_the_tablet(
    tmp_path: Path,
) -> None:
    episode = Episode(ScenarioConfig("fig5", seed=0), tmp_path / "tree.sqlite")
    try:
        assert episode.role_monitor is None
        with pytest.raises(ValueError, match="only the roles policy"):
            episode.tell_mode("student")
        for _ in range(200):
            episode.step()
        result = episode.result()
    finally:
        episode.close()
    assert not result.roles
    assert "roles" not in result.to_dict()


def test_the_tablet_sets_the_mode_and_pins_it_until_it_hands_it_back(tmp_path: Path) -> None:
    episode = Episode(ScenarioConfig("roles", seed=0, policy=Policy.ROLES), tmp_path / "t.sqlite")
    try:
        episode.step()
        episode.tell_mode("student")  # the mode it runs: pinned, nothing to switch
        with pytest.raises(ValueError, match="mode must be one of"):
            episode.tell_mode("teacher")
        while episode.bench.time < 25.0 and episode.step():
            pass  # the learner waits to be shown: inference alone switches within 10 s
        assert not [e for e in episode.events if e["type"] == "mode"]
        episode.tell_mode(None)
        while episode.bench.time < 40.0 and episode.step():
            pass
        inferred = [e for e in episode.events if e["type"] == "mode"]
        assert inferred, "back to inference, the robot follows the person again"
        assert (inferred[0]["mode"], inferred[0]["source"]) == ("instructor", "inferred")
        assert inferred[0]["t"] < 35.0
        before = episode.robot.planner.mode  # type: ignore[attr-defined]
        episode.tell_mode("peer")
        told = [e for e in episode.events if e["type"] == "mode"][-1]
        assert (told["mode"], told["previous"], told["source"]) == ("peer", before, "tablet")
        assert episode.robot.planner.mode is Mode.PEER  # type: ignore[attr-defined]
    finally:
        episode.close()


def test_a_distributed_run_of_the_roles_policy_is_refused_with_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from cobench.apps import cli

    assert cli.main(["run", "roles", "--policy", "roles", "--distributed"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cobench run: a distributed run's robot reads only the bus")
    assert "Traceback" not in err


def test_a_node_of_its_own_refuses_the_roles_policy() -> None:
    from cobench.scenarios.distributed.arguments import config_of
    from cobench.scenarios.node_kinds import EpisodeOptions

    with pytest.raises(ValueError, match="roles policy switches the executive's mode"):
        config_of(EpisodeOptions("roles", 0, "roles", 60.0, None))
    assert config_of(EpisodeOptions("roles", 0, "social", 60.0, None)).scenario == "roles"
