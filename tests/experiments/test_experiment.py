"""``cobench experiment`` and ``cobench study``: the same randomized episodes under every
policy, the files they write, the numbers in them, and the command lines.

Most tests play a fake: :func:`fake_play` returns the dict ``run_scenario(...).to_dict()``
would, built from a real :class:`ScenarioResult` whose metrics are known functions of the
episode's seed and the policy, so the means can be checked by hand. It is a module-level
function, so worker processes can import it too. The tests marked slow play real episodes.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cobench.apps import cli
from cobench.apps.cli import experiment as experiment_cli
from cobench.apps.experiments import runner, sweep
from cobench.apps.experiments.engine import EpisodeJobError
from cobench.apps.experiments.measures import measures_of
from cobench.apps.experiments.runner import StudyOutcome, episode_config
from cobench.apps.experiments.studies import Cell
from cobench.planning import Mode
from cobench.scenarios.config import (
    EpisodeMetrics,
    Policy,
    ScenarioConfig,
    ScenarioResult,
    Variation,
    policies_of,
)
from cobench.scenarios.fluency import Activity

PEER = [p.value for p in policies_of(Mode.PEER)]
"""The peer experiment's policies, in table order: social, proximity, fixed-order, oracle,
random."""

WRITTEN = ["episodes", "episodes.csv", "episodes.json", "results.md", "study.json"]
"""What a study writes into its output folder (``report.html`` too when asked)."""

TEXT_FILES = ["episodes.csv", "episodes.json", "study.json", "results.md", "report.html"]


def fake_metrics(seed: int, k: int, mode: Mode) -> EpisodeMetrics:
    """Known metrics of the episode with ``seed`` under the mode's ``k``-th policy: some
    episodes do not complete, every fifth has no moving arm (no separation), every other one
    no hand-over (no functional delay)."""
    completed = (seed + k) % 4 != 0
    return EpisodeMetrics(
        completed=completed,
        completion_time=30.0 + seed + 10 * k if completed else None,
        conflicts=seed % 3 + k,
        aborts=k * (seed % 2),
        protective_stops=seed % 2,
        idle_time=1.5 * k + 0.25 * seed,
        min_separation=math.inf if seed % 5 == 4 else 0.1 + 0.01 * seed,
        skills_run=3,
        human_idle=10.0 * k + seed,
        robot_idle=20.0 - seed,
        concurrent=40.0 + k,
        functional_delay=None if seed % 2 else 0.5 + k,
        functional_delay_share=1.0,
        followed_intent=1 / (1 + k) if mode is Mode.STUDENT else None,
        wasted_reaches=(seed + k) % 3 if mode is Mode.PEER else None,
        take_up_rounds=1.0 + k if mode is Mode.INSTRUCTOR and completed else None,
        take_up_time=10.0 + seed if mode is Mode.INSTRUCTOR and completed else None,
    )


def fake_play(config: ScenarioConfig) -> dict[str, Any]:
    """What ``engine.play_summary`` returns, for :func:`fake_metrics`: the episode's own
    config, a timeline with one activity after the end (which the Gantt chart leaves out)
    and a person with one entry that is not a number (which the rows leave out)."""
    k = policies_of(config.mode).index(config.policy)
    metrics = fake_metrics(config.seed, k, config.mode)
    end = metrics.completion_time or config.max_time
    result = ScenarioResult(
        config=config,
        completed=metrics.completed,
        sim_time=end,
        min_separation=metrics.min_separation,
        events=[{"t": 0.0, "agent": "robot", "type": "start", "node": None}],
        metrics=metrics,
        timeline=(
            Activity("robot", "left_arm", 0.5, end - 1.0, "task pickup_red"),
            Activity("human", "human", 1.0, 5.0, "reach for blue_block"),
            Activity("robot", "left_arm", end, end + 2.0, "rest"),
        ),
        person={"role": "place_top", "compliance": 0.1 * config.seed, "order": ["a", "b"]},
    )
    return result.to_dict()


def slow_first_play(config: ScenarioConfig) -> dict[str, Any]:
    """The fake, the early episodes finishing last (so that results arrive out of order)."""
    time.sleep(0.03 * max(0, 4 - config.seed))
    return fake_play(config)


def broken_play(config: ScenarioConfig) -> dict[str, Any]:
    """The fake, but the random baseline's episode with seed 1 raises."""
    if config.policy is Policy.RANDOM and config.seed == 1:
        raise KeyError("no such block")
    return fake_play(config)


def refuse(config: ScenarioConfig) -> dict[str, Any]:
    raise AssertionError(f"nothing must be played here, got {config}")


def run(out: Path, episodes: int = 5, mode: str = "peer", **options: Any) -> StudyOutcome:
    """The experiment of ``mode`` on the fake, in this process, without a progress bar."""
    chosen: dict[str, Any] = {"jobs": 1, "play": fake_play, "progress": False}
    chosen.update(options)
    return sweep.run_experiment(mode, episodes, 0, out, **chosen)


def snapshot(folder: Path) -> dict[str, tuple[int, int, bytes]]:
    """Every file in ``folder``: its inode, its mtime and its bytes."""
    return {
        p.name: (p.stat().st_ino, p.stat().st_mtime_ns, p.read_bytes())
        for p in sorted(folder.iterdir())
    }


@pytest.fixture(autouse=True)
def data_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A data directory of the test's own: no participant sessions but the test's."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    return tmp_path / "data"


# -- the episodes ---------------------------------------------------------------------------


def test_episode_i_has_seed_plus_i_and_the_variation_drawn_from_seed_and_i() -> None:
    cell = Cell(Mode.INSTRUCTOR, Policy.NO_DEMO)
    configs = [episode_config(cell, i, 7, "tracker") for i in range(3)]
    assert [c.seed for c in configs] == [7, 8, 9]
    assert all(c.scenario == "fig6" and c.policy is Policy.NO_DEMO for c in configs)
    assert all(c.hand == "tracker" and c.reading == cell.reading for c in configs)
    for i, config in enumerate(configs):
        assert config.variation == Variation.sample(np.random.default_rng([7, i]))
    assert len({c.variation for c in configs}) == 3, "the episodes differ from each other"
    other = Cell(Mode.INSTRUCTOR, Policy.ORACLE)
    assert [episode_config(other, i, 7, "tracker").variation for i in range(3)] == [
        c.variation for c in configs
    ], "another cell plays the same people and tables"


def test_every_policy_plays_the_same_episodes(tmp_path: Path) -> None:
    outcome = run(tmp_path, episodes=4, mode="student")
    assert [cell.policy.value for cell in outcome.study.cells] == [
        p.value for p in policies_of(Mode.STUDENT)
    ]
    for cell, results in outcome.results.items():
        assert [r["seed"] for r in results] == [0, 1, 2, 3]
        assert {r["policy"] for r in results} == {cell.policy.value}
        assert [r["variation"] for r in results] == [
            Variation.sample(np.random.default_rng([0, i])).to_dict() for i in range(4)
        ]


def test_more_episodes_leave_the_first_ones_as_they_were(tmp_path: Path) -> None:
    run(tmp_path, episodes=2)
    before = snapshot(tmp_path / "episodes")
    assert len(before) == 2 * len(PEER)
    outcome = run(tmp_path, episodes=3)
    after = snapshot(tmp_path / "episodes")
    assert {name: after[name] for name in before} == before, "stored episodes not rewritten"
    assert len(after) == 3 * len(PEER)
    assert all(len(results) == 3 for results in outcome.results.values())


# -- the files ------------------------------------------------------------------------------


def test_the_tables_have_one_row_per_episode_and_cell_with_every_column(
    tmp_path: Path,
) -> None:
    outcome = run(tmp_path, episodes=5)
    assert sorted(p.name for p in tmp_path.iterdir()) == WRITTEN
    with (tmp_path / "episodes.csv").open(newline="") as stream:
        table = list(csv.DictReader(stream))
    assert list(table[0]) == [
        "mode", "cell", "policy", "episode", "scenario", "seed", "hand", "speed", "reaction",
        "gesture_noise", "hesitation", "person_compliance", "person_role",
        *EpisodeMetrics.__dataclass_fields__,
    ]  # fmt: skip
    assert [(r["cell"], r["episode"], r["seed"]) for r in table] == [
        (p, str(i), str(i)) for p in PEER for i in range(5)
    ]
    assert {(r["mode"], r["scenario"], r["hand"]) for r in table} == {("peer", "fig5", "model")}
    rows = json.loads((tmp_path / "episodes.json").read_text())
    assert [list(r) for r in rows] == [list(table[0])] * len(table), "JSON rows = CSV rows"
    second = rows[1]
    variation = outcome.results[outcome.study.cells[0]][1]["variation"]
    assert (second["cell"], second["seed"]) == ("social", 1)
    assert second["speed"] == variation["speed"]
    assert second["hesitation"] == variation["hesitation"]
    assert second["person_compliance"] == pytest.approx(0.1)
    assert second["wasted_reaches"] == fake_metrics(1, 0, Mode.PEER).wasted_reaches
    assert float(table[1]["speed"]) == variation["speed"], "the CSV keeps every digit"
    not_completed = table[0]  # social, seed 0
    assert (not_completed["completed"], not_completed["completion_time"]) == ("False", "")
    assert table[4]["min_separation"] == "", "no moving arm: an empty cell"  # social, seed 4
    assert rows[4]["min_separation"] is None


def test_study_json_has_the_documented_shape(tmp_path: Path) -> None:
    outcome = run(tmp_path / "out", episodes=3)
    analysis = json.loads((tmp_path / "out" / "study.json").read_text())
    assert analysis == outcome.analysis
    assert set(analysis) == {
        "title", "study", "command", "episodes", "seed", "hand", "people", "correction", "notes",
        "modes",
    }  # fmt: skip
    assert analysis["people"] == "trail"
    assert analysis["command"] == "cobench experiment --mode peer --episodes 3 --seed 0"
    assert (analysis["study"], analysis["episodes"], analysis["seed"]) == ("experiment-peer", 3, 0)
    assert (analysis["hand"], analysis["correction"]) == ("model", "holm")
    [mode] = analysis["modes"]
    assert set(mode) == {
        "mode", "scenario", "reference", "policies", "metrics", "summary", "effects", "values",
        "timeline", "findings", "population", "participants",
    }  # fmt: skip
    assert mode["participants"] is None, "no participant at the browser in this study"
    assert (mode["mode"], mode["scenario"], mode["reference"]) == ("peer", "fig5", "social")
    assert mode["policies"] == PEER
    names = [m.name for m in measures_of(Mode.PEER)]
    assert [m["name"] for m in mode["metrics"]] == names
    assert names[-1] == "wasted_reaches", "the mode's own measure after the team's"
    assert list(mode["summary"]) == PEER
    assert all(list(mode["summary"][p]) == names for p in PEER)
    assert list(mode["effects"]) == PEER[1:], "every policy but the reference"
    assert all(len(mode["values"][p][m]) == 3 for p in PEER for m in names)
    assert len(mode["findings"]) == len(PEER) - 1
    assert outcome.mode("peer") == mode
    with pytest.raises(KeyError):
        outcome.mode("student")


def test_the_timeline_is_the_references_first_completed_episode_up_to_its_end(
    tmp_path: Path,
) -> None:
    timeline = run(tmp_path, episodes=3).mode("peer")["timeline"]
    # Social's seed 0 does not complete; seed 1 completes at 31 s.
    assert (timeline["policy"], timeline["seed"], timeline["horizon"]) == ("social", 1, 31.0)
    assert [a["label"] for a in timeline["activities"]] == [
        "task pickup_red",
        "reach for blue_block",
    ], "the rest after the end is left out"


def test_the_means_and_paired_differences_come_from_the_episodes(tmp_path: Path) -> None:
    # Social (k = 0), seeds 0..4: seeds 0 and 4 do not complete, seed 4 has no moving arm.
    mode = run(tmp_path, episodes=5).mode("peer")
    social = mode["summary"]["social"]
    assert (social["completed"]["mean"], social["completed"]["n"]) == (pytest.approx(0.6), 5)
    assert mode["values"]["social"]["completed"] == [0.0, 1.0, 1.0, 1.0, 0.0]
    assert mode["values"]["social"]["completion_time"] == [None, 31.0, 32.0, 33.0, None]
    assert social["completion_time"]["mean"] == pytest.approx(32.0)
    assert social["completion_time"]["n"] == 3
    assert social["conflicts"]["mean"] == pytest.approx((0 + 1 + 2 + 0 + 1) / 5)
    assert social["min_separation"]["mean"] == pytest.approx((0.10 + 0.11 + 0.12 + 0.13) / 4)
    assert social["min_separation"]["n"] == 4
    assert social["wasted_reaches"]["mean"] == pytest.approx((0 + 1 + 2 + 0 + 1) / 5)
    assert social["functional_delay"] == {
        "mean": 0.5, "low": 0.5, "high": 0.5, "n": 3, "level": 0.95, "method": "point",
    }  # fmt: skip
    for policy in PEER:
        for name, interval in mode["summary"][policy].items():
            assert interval["low"] <= interval["mean"] <= interval["high"], (policy, name)
    random = mode["summary"]["random"]  # k = 4: seeds 0 and 4 do not complete; 70 + seed
    assert random["completion_time"]["mean"] == pytest.approx((71 + 72 + 73) / 3)
    assert random["aborts"]["mean"] == pytest.approx(4 * 2 / 5)

    # Proximity (k = 1) has one conflict more in every episode: social minus proximity is -1.
    conflicts = mode["effects"]["proximity"]["conflicts"]
    assert (conflicts["difference"], conflicts["low"], conflicts["high"]) == (-1.0, -1.0, -1.0)
    assert conflicts["n"] == 5
    assert conflicts["p_value"] <= conflicts["p_adjusted"] <= 1.0
    # Both completed only seeds 1 and 2 (proximity not seed 3): (31 - 41 + 32 - 42) / 2.
    time_effect = mode["effects"]["proximity"]["completion_time"]
    assert (time_effect["n"], time_effect["difference"]) == (2, pytest.approx(-10.0))
    same = mode["effects"]["proximity"]["robot_idle"]
    assert (same["difference"], same["p_value"]) == (0.0, 1.0), "equal episodes: no difference"


def test_the_same_arguments_write_the_same_bytes(tmp_path: Path) -> None:
    run(tmp_path / "first", episodes=3, report=True)
    run(tmp_path / "second", episodes=3, report=True)
    for name in TEXT_FILES:
        first = (tmp_path / "first" / name).read_bytes()
        assert first == (tmp_path / "second" / name).read_bytes(), name
    assert b"<svg" in (tmp_path / "first" / "report.html").read_bytes()


def test_worker_processes_give_the_results_in_episode_order(tmp_path: Path) -> None:
    serial = run(tmp_path / "serial", episodes=4)
    parallel = run(tmp_path / "parallel", episodes=4, play=slow_first_play, jobs=2)
    for cell, results in parallel.results.items():
        assert [r["seed"] for r in results] == [0, 1, 2, 3], cell.name
    assert parallel.results == serial.results
    for name in ("episodes.csv", "episodes.json", "study.json", "results.md"):
        assert (tmp_path / "parallel" / name).read_bytes() == (
            tmp_path / "serial" / name
        ).read_bytes(), name


# -- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"mode": "teacher"}, r"mode must be one of student\|peer\|instructor, got 'teacher'"),
        ({"mode": "fig5"}, "mode must be one of"),
        ({"episodes": 0}, "episodes must be an int >= 1, got 0"),
        ({"episodes": 2.0}, "episodes must be an int >= 1, got 2.0"),
        ({"episodes": True}, "episodes must be an int >= 1, got True"),
        ({"seed": -1}, "seed must be an int >= 0, got -1"),
        ({"seed": "3"}, "seed must be an int >= 0, got '3'"),
        ({"jobs": 0}, "must be an int >= 1, got 0"),
        ({"hand": "glove"}, r"hand must be one of \('model', 'tracker'\), got 'glove'"),
        ({"cluster": "tcp://127.0.0.1:1", "jobs": 2}, "pass one of cluster and workers"),
    ],
)
def test_bad_arguments_are_refused_and_nothing_is_written(
    tmp_path: Path, arguments: dict[str, Any], message: str
) -> None:
    options: dict[str, Any] = {"mode": "peer", "episodes": 2, "seed": 0}
    options.update(arguments)
    mode, episodes, seed = options.pop("mode"), options.pop("episodes"), options.pop("seed")
    out = tmp_path / "out"
    with pytest.raises(ValueError, match=message):
        sweep.run_experiment(mode, episodes, seed, out, play=refuse, progress=False, **options)
    assert not out.exists()


@pytest.mark.parametrize("where", ["out", "out/deeper"])
def test_an_output_path_on_a_file_is_refused(tmp_path: Path, where: str) -> None:
    (tmp_path / "out").write_text("not a directory")
    with pytest.raises(ValueError, match=r"out is a file; expected a directory"):
        run(tmp_path / where, play=refuse)
    assert (tmp_path / "out").read_text() == "not a directory"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_play_that_cannot_reach_worker_processes_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="must be a module-level function"):
        run(tmp_path / "out", play=lambda config: fake_play(config), jobs=2)
    assert not (tmp_path / "out").exists()


def test_a_failing_episode_names_itself_and_the_study_resumes_from_the_others(
    tmp_path: Path,
) -> None:
    out = tmp_path / "out"
    with pytest.raises(
        EpisodeJobError,
        match=r"episode 'peer\.random\.0001' \(fig5 seed 1 policy random\) failed: KeyError",
    ) as caught:
        run(out, episodes=2, play=broken_play)
    assert list(caught.value.failures) == ["peer.random.0001"]
    assert sorted(p.name for p in out.iterdir()) == ["episodes"], "no table of a broken study"
    stored = snapshot(out / "episodes")
    assert len(stored) == 2 * len(PEER) - 1

    outcome = run(out, episodes=2)
    assert {name: snapshot(out / "episodes")[name] for name in stored} == stored
    assert [r["seed"] for r in outcome.results[outcome.study.cells[-1]]] == [0, 1]
    assert sorted(p.name for p in out.iterdir()) == WRITTEN


# -- the command line -----------------------------------------------------------------------


def playing(play: Callable[[ScenarioConfig], dict[str, Any]], function: Any) -> Any:
    """``function`` (``run_experiment`` or ``run_study``) with ``play`` instead of the real
    episodes: what the command line calls, nothing else changed."""
    return functools.partial(function, play=play)


@pytest.fixture
def fake_episodes(monkeypatch: pytest.MonkeyPatch) -> None:
    """``cobench experiment`` and ``cobench study`` play the fake."""
    monkeypatch.setattr(sweep, "run_experiment", playing(fake_play, sweep.run_experiment))
    monkeypatch.setattr(experiment_cli, "run_study", playing(fake_play, runner.run_study))


@pytest.mark.usefixtures("fake_episodes")
def test_json_prints_exactly_one_json_object_and_the_bar_stays_on_stderr(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--mode", "student", "--episodes", "3", "--seed", "2", "--out", str(tmp_path)]
    assert cli.main(["experiment", *argv, "--jobs", "1", "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.out.endswith("\n")
    assert captured.out.count("\n") == 1, "one line, one object"
    analysis = json.loads(captured.out)
    assert analysis == json.loads((tmp_path / "study.json").read_text())
    assert analysis["command"] == "cobench experiment --mode student --episodes 3 --seed 2"
    assert [m["mode"] for m in analysis["modes"]] == ["student"]
    assert "15/15" in captured.err, "the progress bar counts the episodes on stderr"


@pytest.mark.usefixtures("fake_episodes")
def test_people_who_read_the_arm_by_its_force_play_the_same_people_and_say_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["experiment", "--mode", "peer", "--episodes", "2", "--jobs", "1", "--no-progress"]
    assert cli.main([*base, "--out", str(tmp_path / "trail"), "--json"]) == 0
    capsys.readouterr()
    argv = [*base, "--out", str(tmp_path / "projection"), "--people", "projection"]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    command = "cobench experiment --mode peer --episodes 2 --seed 0 --people projection"
    assert (
        out.splitlines()[0]
        == f"{command} (hand samples from the model, people reading projections)"
    )
    stored = {
        folder: json.loads((tmp_path / folder / "episodes" / "peer.social.0001.json").read_text())
        for folder in ("trail", "projection")
    }
    projected = stored["projection"]["config"]["variation"]
    assert projected.pop("projects_arm") is True
    assert stored["trail"]["config"]["variation"].pop("projects_arm") is False
    assert projected == stored["trail"]["config"]["variation"], "the same person and table"
    assert (
        json.loads((tmp_path / "projection" / "study.json").read_text())["people"] == "projection"
    )
    with pytest.raises(SystemExit):
        cli.main([*base, "--people", "telepathy"])
    assert "invalid choice: 'telepathy'" in capsys.readouterr().err


@pytest.mark.usefixtures("fake_episodes")
def test_without_json_the_table_of_the_policies_is_printed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert (
        cli.main(
            ["experiment", "--mode", "peer", "--episodes", "2", "--jobs", "1", "--no-progress"]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert captured.err == ""
    lines = captured.out.splitlines()
    command = "cobench experiment --mode peer --episodes 2 --seed 0"
    assert lines[0] == f"{command} (hand samples from the model)"
    assert lines[2] == "peer mode (fig5), means per episode:"
    assert lines[3].split()[:2] == ["policy", "completed"]
    assert [line.split()[0] for line in lines[4:9]] == PEER
    assert lines[4].split()[1] == "1/2", "social completed seed 1, not seed 0"
    assert lines[-1].endswith(f"files in {Path('experiments-out') / 'peer'})")
    assert (tmp_path / "experiments-out" / "peer" / "study.json").is_file(), "default --out"


@pytest.mark.usefixtures("fake_episodes")
def test_a_study_file_runs_from_the_command_line_with_a_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study = tmp_path / "tiny.yaml"
    study.write_text("cells:\n  - {mode: peer, policy: oracle}\n")
    argv = ["study", str(study), "--episodes", "2", "--out", str(tmp_path / "o")]
    assert cli.main([*argv, "--jobs", "1", "--no-progress", "--report"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"cobench study {study} --episodes 2 --seed 0 (hand samples")
    assert [line.split()[0] for line in out.splitlines()[4:6]] == ["social", "oracle"]
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == sorted([*WRITTEN, "report.html"])


@pytest.mark.usefixtures("fake_episodes")
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["experiment", "--mode", "peer", "--episodes", "0"],
            "episodes must be an int >= 1, got 0",
        ),
        (["experiment", "--mode", "peer", "--seed", "-1"], "seed must be an int >= 0, got -1"),
        (["experiment", "--mode", "peer", "--jobs", "0"], "must be an int >= 1, got 0"),
        (["study", "smoke", "--episodes", "-2"], "episodes must be an int >= 1, got -2"),
        (["study", "nope"], "no study 'nope': expected one of"),
    ],
)
def test_a_bad_value_exits_2_with_a_message_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    assert cli.main([*argv, "--out", str(tmp_path / "o")]) == 2
    captured = capsys.readouterr()
    assert f"cobench {argv[0]}: error: " in captured.err
    assert message in captured.err
    assert captured.out == ""
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["experiment"],
        ["experiment", "--mode", "teacher"],
        ["experiment", "--mode", "peer", "--episodes", "many"],
        ["experiment", "--mode", "peer", "--hand", "glove"],
        ["study"],
        ["study", "smoke", "--jobs", "two"],
    ],
)
def test_a_malformed_command_line_exits_2(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    assert exit_.value.code == 2
    assert "error:" in capsys.readouterr().err


# -- real episodes --------------------------------------------------------------------------


@pytest.mark.slow
def test_the_real_play_gives_peer_episodes_from_worker_processes(tmp_path: Path) -> None:
    outcome = sweep.run_experiment("peer", 2, 0, tmp_path, jobs=2, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == WRITTEN
    assert len(list((tmp_path / "episodes").iterdir())) == 2 * len(PEER)
    for cell, results in outcome.results.items():
        assert [(r["scenario"], r["seed"]) for r in results] == [("fig5", 0), ("fig5", 1)]
        assert {r["policy"] for r in results} == {cell.policy.value}
    mode = outcome.mode("peer")
    for policy in PEER:
        completed = mode["summary"][policy]["completed"]
        assert completed["n"] == 2
        assert 0.0 <= completed["mean"] <= 1.0
    assert mode["timeline"]["activities"], "the reference's episode has a timeline"


@pytest.mark.slow
def test_cobench_study_plays_a_study_file_once_and_a_second_run_plays_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    study = tmp_path / "tiny.json"
    study.write_text(
        json.dumps({"name": "tiny", "cells": [{"mode": "peer", "policy": "proximity"}]})
    )
    out = tmp_path / "out"
    argv = ["study", str(study), "--episodes", "1", "--jobs", "1", "--out", str(out)]
    assert cli.main([*argv, "--report", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert [line.split()[0] for line in printed.splitlines()[4:6]] == ["social", "proximity"]
    assert sorted(p.name for p in out.iterdir()) == sorted([*WRITTEN, "report.html"])
    episodes = snapshot(out / "episodes")
    assert sorted(episodes) == ["peer.proximity.0000.json", "peer.social.0000.json"]
    files = {name: (out / name).read_bytes() for name in TEXT_FILES}
    assert json.loads(files["study.json"])["modes"][0]["policies"] == ["social", "proximity"]

    # The second run finds every episode in the store: a play that refuses is never called.
    monkeypatch.setattr(experiment_cli, "run_study", playing(refuse, runner.run_study))
    assert cli.main([*argv, "--report", "--no-progress"]) == 0
    assert snapshot(out / "episodes") == episodes, "no episode file rewritten"
    assert {name: (out / name).read_bytes() for name in TEXT_FILES} == files
