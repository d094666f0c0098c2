"""The scenario suite's registry and the hooks an Episode calls, in their fixed order."""

from __future__ import annotations

import itertools
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pytest

from cobench.planning import Mode
from cobench.scenarios import registry
from cobench.scenarios.config import MODE_SCENARIOS, SCENARIOS, ScenarioConfig
from cobench.scenarios.episode import TICK, Episode
from cobench.scenarios.figures import PeerScenario
from cobench.scenarios.registry import ScenarioSpec, register, scenario


def test_the_suite_is_the_papers_three_figures_and_the_person_who_changes_role() -> None:
    assert list(registry.REGISTRY) == ["fig4", "fig5", "fig6", "roles"]
    assert SCENARIOS == {
        "fig4": Mode.STUDENT,
        "fig5": Mode.PEER,
        "fig6": Mode.INSTRUCTOR,
        "roles": Mode.STUDENT,
    }
    assert MODE_SCENARIOS == {Mode.STUDENT: "fig4", Mode.PEER: "fig5", Mode.INSTRUCTOR: "fig6"}
    assert scenario("fig5").robot_start == 1.0
    assert registry.for_mode(Mode.INSTRUCTOR).name == "fig6"


def test_an_unknown_scenario_is_refused_naming_the_suite() -> None:
    with pytest.raises(
        ValueError, match=r"unknown scenario 'fig7'.*\['fig4', 'fig5', 'fig6', 'roles'\]"
    ):
        ScenarioConfig("fig7")
    with pytest.raises(ValueError, match="unknown scenario"):
        scenario("")


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        (ScenarioSpec("fig5", Mode.PEER, 0.0, "m:C", "again"), "registered already"),
        (ScenarioSpec("bad name", Mode.PEER, 0.0, "m:C", "x"), "letters, digits"),
        (ScenarioSpec("nohooks", Mode.PEER, 0.0, "module.Class", "x"), "'module:Class'"),
    ],
)
def test_a_bad_registration_is_refused_and_changes_nothing(
    spec: ScenarioSpec, message: str
) -> None:
    before = dict(registry.REGISTRY)
    with pytest.raises(ValueError, match=message):
        register(spec)
    assert dict(registry.REGISTRY) == before


CALLS: list[tuple[str, float]] = []


class RecordingPeer(PeerScenario):
    """A lab's own scenario: fig5's human, its goal reached after half a second; it logs the
    hooks as the Episode calls them."""

    def initialize_episode(self, episode: Episode) -> Any:
        CALLS.append(("initialize_episode", episode.bench.time))
        return super().initialize_episode(episode)

    def before_step(self, episode: Episode, t: float) -> None:
        CALLS.append(("before_step", t))
        super().before_step(episode, t)

    def after_step(self, episode: Episode, t: float) -> None:
        CALLS.append(("after_step", t))

    def should_terminate(self, episode: Episode, snapshot: Mapping[str, Any]) -> bool:
        CALLS.append(("should_terminate", episode.bench.time))
        return episode.bench.time >= 0.5

    def goal_node(self, episode: Episode) -> str:
        return "half_a_second"

    def metrics(self, episode: Episode, events: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        return {"guided": 0.25}


def test_an_episode_calls_a_registered_scenarios_hooks_in_order(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    spec = ScenarioSpec("half_second", Mode.PEER, 0.2, f"{__name__}:RecordingPeer", "test")
    monkeypatch.setitem(registry._REGISTRY, spec.name, spec)
    CALLS.clear()
    with tempfile.TemporaryDirectory() as folder:
        episode = Episode(ScenarioConfig("half_second", max_time=5.0), Path(folder) / "t.db")
        try:
            result = episode.run()
        finally:
            episode.close()
    assert CALLS[0][0] == "initialize_episode"
    ticks = [name for name, _ in CALLS[1:] if name != "should_terminate"]
    assert ticks[:4] == ["before_step", "after_step", "before_step", "after_step"]
    checks = [t for name, t in CALLS if name == "should_terminate"]
    assert len(checks) >= 5
    assert all(0.09 < b - a < 0.11 for a, b in itertools.pairwise(checks))
    assert result.completed
    assert result.metrics.guided == 0.25
    assert result.events[-1]["type"] == "complete"
    assert result.events[-1]["node"] == "half_a_second"
    assert result.sim_time == pytest.approx(0.5, abs=0.15)
    assert SCENARIOS["half_second"] is Mode.PEER, "the suite's views follow the registry"
    assert MODE_SCENARIOS[Mode.PEER] == "fig5", "the first scenario of a mode stays its own"
    robot_events = [e for e in result.events if e["agent"] == "robot"]
    assert robot_events, "the robot acted"
    assert min(e["t"] for e in robot_events) >= 0.2 - TICK, "the robot starts at robot_start"
