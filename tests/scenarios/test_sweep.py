"""``cobench experiment``: the same randomized episodes under every policy, files and summary."""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from cobench.apps.cli import experiment as experiment_cli
from cobench.apps.experiments import sweep
from cobench.scenarios.config import (
    EpisodeMetrics,
    Policy,
    ScenarioConfig,
    ScenarioResult,
    Variation,
)
from cobench.scene.layout import BLOCK_NAMES

POLICY_INDEX = {Policy.SOCIAL: 0, Policy.RANDOM: 1, Policy.LEAD2: 2}

REQUIRED_METRICS = {
    "conflicts_mean",
    "completion_time_mean",
    "completion_rate",
    "aborts_mean",
    "protective_stops_mean",
    "idle_time_mean",
    "min_separation_min",
    "min_separation_mean",
    "episodes",
}

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def fake_metrics(seed: int, policy: Policy) -> EpisodeMetrics:
    """Known metrics from the seed and the policy: some episodes do not complete, and in
    every fifth no arm moved (infinite separation)."""
    k = POLICY_INDEX[policy]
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
    )


def fake_runner(config: ScenarioConfig) -> ScenarioResult:
    """A stand-in for ``run_scenario`` (module level, so spawned workers can import it)."""
    metrics = fake_metrics(config.seed, config.policy)
    return ScenarioResult(
        config=config,
        completed=metrics.completed,
        sim_time=metrics.completion_time or config.max_time,
        min_separation=metrics.min_separation,
        events=[{"t": 0.0, "agent": "robot", "type": "start", "node": None}],
        metrics=metrics,
    )


def slow_first_runner(config: ScenarioConfig) -> ScenarioResult:
    """The fake, with early episodes finishing last (to scramble the completion order)."""
    time.sleep(0.05 * max(0, 4 - config.seed))
    return fake_runner(config)


def never_completes(config: ScenarioConfig) -> ScenarioResult:
    metrics = EpisodeMetrics(False, None, 0, 0, 0, 120.0, math.inf, 0)
    return ScenarioResult(config, False, config.max_time, math.inf, [], metrics)


def run(
    out: Path, episodes: int = 5, mode: str = "peer", **kwargs: object
) -> sweep.ExperimentReport:
    options: dict[str, object] = {"jobs": 1, "runner": fake_runner, "progress": False}
    options.update(kwargs)
    return sweep.run_experiment(mode, episodes, 0, out, **options)  # type: ignore[arg-type]


def test_episode_i_has_seed_plus_i_and_its_own_sampled_variation() -> None:
    configs = sweep.episode_configs("instructor", 3, 7, Policy.SOCIAL)
    assert [c.seed for c in configs] == [7, 8, 9]
    assert all(c.scenario == "fig6" and c.policy is Policy.SOCIAL for c in configs)
    for i, config in enumerate(configs):
        assert config.variation == Variation.sample(np.random.default_rng([7, i]))
    assert len({c.variation for c in configs}) == 3, "episodes differ from each other"
    assert sweep.episode_configs("instructor", 5, 7, Policy.SOCIAL)[:3] == configs, (
        "more episodes do not change the first ones"
    )


def test_every_policy_plays_the_same_episodes(tmp_path: Path) -> None:
    played: list[ScenarioConfig] = []

    def recording(config: ScenarioConfig) -> ScenarioResult:
        played.append(config)
        return fake_runner(config)

    run(tmp_path, episodes=4, runner=recording)
    by_policy = {p: [(c.seed, c.variation) for c in played if c.policy is p] for p in Policy}
    assert len(played) == 12
    assert by_policy[Policy.SOCIAL] == by_policy[Policy.RANDOM] == by_policy[Policy.LEAD2]
    assert [seed for seed, _ in by_policy[Policy.SOCIAL]] == [0, 1, 2, 3]


def test_the_tables_have_one_row_per_episode_and_policy_with_every_column(
    tmp_path: Path,
) -> None:
    report = run(tmp_path, episodes=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(sweep.FILES)
    with (tmp_path / "episodes.csv").open(newline="") as stream:
        table = list(csv.DictReader(stream))
    shift_columns = [f"{b}_{axis}" for b in BLOCK_NAMES for axis in ("dx", "dy")]
    assert list(table[0]) == [
        "policy", "episode", "scenario", "seed", "speed", "reaction", "gesture_noise",
        *shift_columns, *sweep.METRIC_FIELDS,
    ]  # fmt: skip
    assert [(r["policy"], r["episode"]) for r in table] == [
        (p, str(i)) for p in ("social", "random", "lead2") for i in range(3)
    ]
    rows = json.loads((tmp_path / "episodes.json").read_text())
    assert len(rows) == 9
    assert [list(r) for r in rows] == [list(table[0])] * 9, "the JSON rows are the CSV rows"
    second = rows[1]
    variation = report.results[Policy.SOCIAL][1].config.variation
    assert second["seed"] == 1
    assert second["speed"] == variation.speed
    assert second[f"{BLOCK_NAMES[0]}_dx"] == variation.block_shifts[0][1]
    assert second["conflicts"] == fake_metrics(1, Policy.SOCIAL).conflicts
    assert float(table[1]["speed"]) == variation.speed, "the CSV keeps every digit"
    not_completed = next(r for r in table if r["completed"] == "False")
    assert not_completed["completion_time"] == "", "no completion time is an empty cell"


def test_the_summary_has_the_documented_shape(tmp_path: Path) -> None:
    report = run(tmp_path / "out", episodes=3)
    summary = report.to_dict()
    assert set(summary) == {"mode", "episodes", "seed", "hand", "metrics", "baselines", "out"}
    assert summary["hand"] == "model"
    assert (summary["mode"], summary["episodes"], summary["seed"]) == ("peer", 3, 0)
    assert summary["out"] == str(tmp_path / "out")
    assert set(summary["baselines"]) == {"random", "lead2"}
    for metrics in (summary["metrics"], *summary["baselines"].values()):
        assert set(metrics) >= REQUIRED_METRICS
        assert metrics["episodes"] == 3
    assert json.loads((tmp_path / "out" / "summary.json").read_text()) == summary
    json.dumps(summary, allow_nan=False)


def test_the_means_come_from_the_episodes_metrics(tmp_path: Path) -> None:
    # Social, seeds 0..4: seeds 0 and 4 do not complete, seed 4 has no moving arm.
    social = run(tmp_path, episodes=5).to_dict()["metrics"]
    assert social["completion_rate"] == pytest.approx(3 / 5)
    assert social["completion_time_mean"] == pytest.approx((31 + 32 + 33) / 3)
    assert social["conflicts_mean"] == pytest.approx((0 + 1 + 2 + 0 + 1) / 5)
    assert social["aborts_mean"] == 0
    assert social["protective_stops_mean"] == pytest.approx(2 / 5)
    assert social["idle_time_mean"] == pytest.approx(0.25 * (0 + 1 + 2 + 3 + 4) / 5)
    assert social["min_separation_min"] == pytest.approx(0.10)
    assert social["min_separation_mean"] == pytest.approx((0.10 + 0.11 + 0.12 + 0.13) / 4)
    lead2 = run(tmp_path, episodes=5).to_dict()["baselines"]["lead2"]
    # Lead 2 (k = 2), seeds 0..4: seed 2 does not complete; times 30 + seed + 20.
    assert lead2["completion_rate"] == pytest.approx(4 / 5)
    assert lead2["completion_time_mean"] == pytest.approx((50 + 51 + 53 + 54) / 4)
    assert lead2["aborts_mean"] == pytest.approx(2 * 2 / 5)


def test_no_completed_episode_gives_no_completion_time_and_no_separation(
    tmp_path: Path,
) -> None:
    report = run(tmp_path, episodes=2, runner=never_completes)
    for summary in report.summaries.values():
        assert summary.completion_time_mean is None
        assert summary.completion_rate == 0
        assert summary.min_separation_min is None
        assert summary.min_separation_mean is None
    assert (tmp_path / "completion_time.png").read_bytes().startswith(PNG_SIGNATURE)


def test_the_plots_are_png_images(tmp_path: Path) -> None:
    run(tmp_path, episodes=4)
    for name in ("completion_time", "conflicts", "aborts", "idle_time", "min_separation"):
        image = (tmp_path / f"{name}.png").read_bytes()
        assert image.startswith(PNG_SIGNATURE), name
        assert len(image) > 10_000, f"{name}.png is suspiciously small ({len(image)} bytes)"


def test_the_same_arguments_write_the_same_bytes(tmp_path: Path) -> None:
    run(tmp_path, episodes=3)
    first = {name: (tmp_path / name).read_bytes() for name in sweep.FILES}
    run(tmp_path, episodes=3)
    assert {name: (tmp_path / name).read_bytes() for name in sweep.FILES} == first


def test_worker_processes_give_the_results_in_episode_order(tmp_path: Path) -> None:
    serial = run(tmp_path / "serial", episodes=4)
    parallel = run(tmp_path / "parallel", episodes=4, runner=slow_first_runner, jobs=2)
    for policy in Policy:
        assert [r.config.seed for r in parallel.results[policy]] == [0, 1, 2, 3]
    for name in ("episodes.csv", "episodes.json"):
        assert (tmp_path / "parallel" / name).read_bytes() == (
            tmp_path / "serial" / name
        ).read_bytes()
    assert parallel.summaries == serial.summaries


def refuse(config: ScenarioConfig) -> ScenarioResult:
    raise AssertionError("nothing must run on bad input")


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"mode": "teacher"}, "mode must be one of student|peer|instructor"),
        ({"mode": "fig5"}, "mode must be one of"),
        ({"episodes": 0}, "episodes must be an int >= 1, got 0"),
        ({"episodes": 2.0}, "episodes must be an int >= 1"),
        ({"episodes": True}, "episodes must be an int >= 1"),
        ({"seed": -1}, "seed must be an int >= 0, got -1"),
        ({"seed": "3"}, "seed must be an int >= 0"),
        ({"jobs": 0}, "jobs must be an int >= 1, got 0"),
    ],
)
def test_bad_arguments_are_refused_and_nothing_is_written(
    tmp_path: Path, arguments: dict[str, object], message: str
) -> None:
    options: dict[str, object] = {"mode": "peer", "episodes": 2, "seed": 0}
    options.update(arguments)
    out = tmp_path / "out"
    with pytest.raises(ValueError, match=message):
        sweep.run_experiment(
            options.pop("mode"),  # type: ignore[arg-type]
            options.pop("episodes"),  # type: ignore[arg-type]
            options.pop("seed"),  # type: ignore[arg-type]
            out,
            runner=refuse,
            progress=False,
            **options,  # type: ignore[arg-type]
        )
    assert not out.exists()


@pytest.mark.parametrize("where", ["out", "out/deeper"])
def test_an_output_path_on_a_file_is_refused(tmp_path: Path, where: str) -> None:
    (tmp_path / "out").write_text("not a directory")
    with pytest.raises(ValueError, match="is a file; expected a directory"):
        run(tmp_path / where, runner=refuse)
    assert (tmp_path / "out").read_text() == "not a directory"


def test_a_runner_that_cannot_reach_worker_processes_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="must be a module-level function"):
        run(tmp_path / "out", runner=lambda config: fake_runner(config), jobs=2)
    assert not (tmp_path / "out").exists()


def test_a_failing_episode_names_itself_and_writes_nothing(tmp_path: Path) -> None:
    def broken(config: ScenarioConfig) -> ScenarioResult:
        if config.policy is Policy.LEAD2 and config.seed == 1:
            raise KeyError("no such block")
        return fake_runner(config)

    with pytest.raises(sweep.EpisodeError, match="fig5 seed 1 policy lead2 failed: KeyError"):
        run(tmp_path / "out", runner=broken)
    assert not (tmp_path / "out").exists()


def test_a_runner_that_plays_another_episode_is_caught(tmp_path: Path) -> None:
    def confused(config: ScenarioConfig) -> ScenarioResult:
        return fake_runner(ScenarioConfig(config.scenario, seed=config.seed + 1))

    with pytest.raises(RuntimeError, match="asked for fig5 seed 0 policy social"):
        run(tmp_path / "out", runner=confused)


# The command line.


def parser() -> argparse.ArgumentParser:
    root = argparse.ArgumentParser(prog="cobench")
    experiment_cli.add_parser(root.add_subparsers(dest="command"))
    return root


def cli(argv: list[str]) -> int:
    args = parser().parse_args(["experiment", *argv])
    assert args.func is args.handler
    return int(args.func(args))


@pytest.fixture
def fake_default_runner(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sweep, "default_runner", lambda: fake_runner)


@pytest.mark.usefixtures("fake_default_runner")
def test_json_prints_exactly_one_json_object_and_the_bar_stays_on_stderr(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--mode", "student", "--episodes", "3", "--seed", "2", "--out", str(tmp_path)]
    assert cli([*argv, "--jobs", "1", "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.out.endswith("\n")
    assert captured.out.count("\n") == 1, "one line, one object"
    report = json.loads(captured.out)
    assert (report["mode"], report["episodes"], report["seed"]) == ("student", 3, 2)
    assert report == json.loads((tmp_path / "summary.json").read_text())
    assert "9/9" in captured.err, "the progress bar counts the episodes on stderr"


@pytest.mark.usefixtures("fake_default_runner")
def test_without_json_a_table_of_the_policies_is_printed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert cli(["--mode", "peer", "--episodes", "2", "--jobs", "1", "--no-progress"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert [line.split()[0] for line in lines[2:5]] == ["social", "random", "lead2"]
    assert captured.err == ""
    assert (tmp_path / "experiments-out" / "peer" / "summary.json").is_file(), "default --out"


@pytest.mark.usefixtures("fake_default_runner")
def test_a_bad_value_exits_2_with_a_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli(["--mode", "peer", "--episodes", "0", "--out", str(tmp_path / "o")]) == 2
    captured = capsys.readouterr()
    assert "episodes must be an int >= 1, got 0" in captured.err
    assert captured.out == ""
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "argv", [["--mode", "teacher"], [], ["--mode", "peer", "--episodes", "many"]]
)
def test_a_malformed_command_line_exits_2(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_:
        parser().parse_args(["experiment", *argv])
    assert exit_.value.code == 2
    assert "error:" in capsys.readouterr().err


@pytest.mark.slow
def test_the_real_runner_plays_peer_episodes_in_worker_processes(tmp_path: Path) -> None:
    report = sweep.run_experiment("peer", 2, 0, tmp_path, jobs=2, progress=False)
    summary = report.to_dict()
    assert set(summary) == {"mode", "episodes", "seed", "hand", "metrics", "baselines", "out"}
    assert summary["mode"] == "peer"
    for metrics in (summary["metrics"], *summary["baselines"].values()):
        assert set(metrics) >= REQUIRED_METRICS
        assert metrics["episodes"] == 2
        assert 0 <= metrics["completion_rate"] <= 1
    for policy in Policy:
        assert [r.config.seed for r in report.results[policy]] == [0, 1]
        assert all(r.config.policy is policy for r in report.results[policy])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(sweep.FILES)
