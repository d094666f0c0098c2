"""``cobench experiment``: the paper's planner against baselines on randomized episodes.

An experiment draws ``episodes`` random episodes of one mode's scenario (a seed and a
:class:`Variation` each) and plays every one of them under the paper's planner
(:attr:`Policy.SOCIAL`) and under each baseline (:attr:`Policy.RANDOM`,
:attr:`Policy.LEAD2`), so the policies are compared on the same humans and the same tables.
Episodes run across the cores; the files written (``episodes.csv``, ``episodes.json``,
``summary.json`` and one PNG per metric) depend only on the arguments, byte for byte.
"""

from __future__ import annotations

import csv
import io
import json
import math
import multiprocessing
import os
import pickle
import sys
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, cast

import numpy as np
from tqdm import tqdm

from cobench.planning import Mode
from cobench.scenarios.config import (
    MODE_SCENARIOS,
    EpisodeMetrics,
    Policy,
    ScenarioConfig,
    ScenarioResult,
    Variation,
)

Runner = Callable[[ScenarioConfig], ScenarioResult]
"""Plays one episode (``cobench.scenarios.run_scenario``, or a fake in tests)."""

MODES: tuple[str, ...] = tuple(mode.value for mode in MODE_SCENARIOS)
"""The modes an experiment can run: ``student``, ``peer``, ``instructor``."""

POLICIES: tuple[Policy, ...] = (Policy.SOCIAL, Policy.RANDOM, Policy.LEAD2)
"""The paper's planner first, then the baselines: the order of rows, tables and plots."""

BASELINES: tuple[Policy, ...] = (Policy.RANDOM, Policy.LEAD2)
"""The policies the paper's planner is compared against."""

METRIC_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(EpisodeMetrics))
"""Every :class:`EpisodeMetrics` field, each a column of ``episodes.csv``."""

FILES: tuple[str, ...] = (
    "episodes.csv",
    "episodes.json",
    "summary.json",
    "completion_time.png",
    "conflicts.png",
    "aborts.png",
    "idle_time.png",
    "min_separation.png",
)
"""What :func:`run_experiment` writes into its output directory (and nothing else)."""


def default_runner() -> Runner:
    """The real episode runner, ``cobench.scenarios.run_scenario``.

    Looked up at call time, so importing this module does not load the simulator, and tests
    can replace this lookup.
    """
    import importlib

    scenarios = importlib.import_module("cobench.scenarios")
    runner = getattr(scenarios, "run_scenario", None)
    if runner is None:
        raise RuntimeError(
            "cobench.scenarios has no run_scenario: the scenario runner is not "
            "installed; pass runner= explicitly"
        )
    return cast(Runner, runner)


def _check_mode(mode: object) -> Mode:
    if not isinstance(mode, str) or mode not in MODES:
        raise ValueError(f"mode must be one of {'|'.join(MODES)}, got {mode!r}")
    return Mode(mode)


def _check_count(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return value


def _check_out_dir(out_dir: Path) -> None:
    """Refuse an output path that is, or lies under, something that is not a directory."""
    for path in (out_dir, *out_dir.parents):
        if path.exists():
            if not path.is_dir():
                where = "is" if path == out_dir else f"lies under {str(path)!r}, which is"
                raise ValueError(
                    f"out_dir {str(out_dir)!r} {where} a file; expected a directory (or a "
                    "path that does not exist yet, to be created)"
                )
            return


def episode_configs(
    mode: str | Mode, episodes: int, seed: int, policy: Policy | str, hand: str = "model"
) -> list[ScenarioConfig]:
    """The episodes of an experiment under one policy.

    Episode ``i`` has seed ``seed + i`` and the variation sampled from
    ``np.random.default_rng([seed, i])``: neither depends on the policy, so every policy is
    played on the same episodes, and adding episodes does not change the first ones.

    Raises:
        ValueError: ``mode`` is not ``student|peer|instructor``, ``episodes`` is not an int
            >= 1, ``seed`` is not an int >= 0, or ``policy`` is not a :class:`Policy`.
    """
    scenario = MODE_SCENARIOS[_check_mode(mode)]
    _check_count("episodes", episodes, 1)
    _check_count("seed", seed, 0)
    try:
        chosen = Policy(policy)
    except ValueError:
        raise ValueError(
            f"policy must be one of {'|'.join(p.value for p in Policy)}, got {policy!r}"
        ) from None
    return [
        ScenarioConfig(
            scenario,
            seed=seed + i,
            policy=chosen,
            variation=Variation.sample(np.random.default_rng([seed, i])),
            hand=hand,
        )
        for i in range(episodes)
    ]


def _mean(values: Sequence[float]) -> float | None:
    return math.fsum(values) / len(values) if values else None


@dataclass(frozen=True, slots=True)
class PolicySummary:
    """One policy's metrics over an experiment's episodes.

    Attributes:
        episodes: how many episodes were played.
        completed: how many of them reached the scenario's goal.
        completion_rate: ``completed / episodes``.
        completion_time_mean: mean sim seconds to completion over the completed episodes
            (``None`` if none completed): an episode that did not finish has no completion
            time, so it counts only in ``completion_rate``.
        conflicts_mean, aborts_mean, protective_stops_mean, skills_run_mean: per episode.
        idle_time_mean: mean sim seconds the robot idled per episode.
        min_separation_min, min_separation_mean: the smallest and the mean per-episode
            minimum hand-to-moving-arm distance (m) over the episodes in which an arm moved
            (``None`` if no arm ever moved).
        guided_mean: student mode: the mean fraction of the robot's skills that were the
            one the instructor last gestured at (``None`` in the other modes).
    """

    episodes: int
    completed: int
    completion_rate: float
    completion_time_mean: float | None
    conflicts_mean: float
    aborts_mean: float
    protective_stops_mean: float
    idle_time_mean: float
    skills_run_mean: float
    min_separation_min: float | None
    min_separation_mean: float | None
    guided_mean: float | None = None

    @classmethod
    def of(cls, metrics: Sequence[EpisodeMetrics]) -> PolicySummary:
        """Summarize the episodes' metrics (at least one episode)."""
        if not metrics:
            raise ValueError("cannot summarize zero episodes; expected at least one")
        n = len(metrics)
        times = [
            m.completion_time for m in metrics if m.completed and m.completion_time is not None
        ]
        separations = [m.min_separation for m in metrics if not math.isinf(m.min_separation)]
        completed = sum(1 for m in metrics if m.completed)
        return cls(
            episodes=n,
            completed=completed,
            completion_rate=completed / n,
            completion_time_mean=_mean(times),
            conflicts_mean=math.fsum(m.conflicts for m in metrics) / n,
            aborts_mean=math.fsum(m.aborts for m in metrics) / n,
            protective_stops_mean=math.fsum(m.protective_stops for m in metrics) / n,
            idle_time_mean=math.fsum(m.idle_time for m in metrics) / n,
            skills_run_mean=math.fsum(m.skills_run for m in metrics) / n,
            min_separation_min=min(separations) if separations else None,
            min_separation_mean=_mean(separations),
            guided_mean=_mean([m.guided for m in metrics if m.guided is not None]),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (the field names as keys)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True, slots=True)
class ExperimentReport:
    """What an experiment found, and where it wrote its files.

    Attributes:
        mode: the robot's mode (which scenario was played).
        episodes, seed: as given to :func:`run_experiment`.
        out: the directory holding the files in :data:`FILES`.
        summaries: policy -> its summary, for every policy in :data:`POLICIES`.
        results: policy -> its episodes' results, in episode order.
    """

    mode: Mode
    episodes: int
    seed: int
    out: Path
    summaries: Mapping[Policy, PolicySummary]
    results: Mapping[Policy, tuple[ScenarioResult, ...]]

    @property
    def metrics(self) -> PolicySummary:
        """The paper's planner's summary."""
        return self.summaries[Policy.SOCIAL]

    @property
    def hand(self) -> str:
        """Where the episodes' hand samples came from (``model`` or ``tracker``)."""
        return self.results[Policy.SOCIAL][0].config.hand

    def to_dict(self) -> dict[str, Any]:
        """The object ``summary.json`` holds and ``cobench experiment --json`` prints."""
        return {
            "mode": self.mode.value,
            "episodes": self.episodes,
            "seed": self.seed,
            "hand": self.hand,
            "metrics": self.metrics.to_dict(),
            "baselines": {p.value: self.summaries[p].to_dict() for p in BASELINES},
            "out": str(self.out),
        }


def episode_rows(report: ExperimentReport) -> list[dict[str, Any]]:
    """One flat row per episode per policy (policies in :data:`POLICIES` order, then
    episodes): policy, episode, scenario, seed, the variation (``speed``, ``reaction``,
    ``gesture_noise``, then ``<block>_dx`` and ``<block>_dy`` per shifted block) and every
    :class:`EpisodeMetrics` field (an infinite ``min_separation`` becomes ``None``)."""
    results = [(p, i, r) for p in POLICIES for i, r in enumerate(report.results[p])]
    blocks = list(
        dict.fromkeys(b for _, _, r in results for b, *_ in r.config.variation.block_shifts)
    )
    rows = []
    for policy, episode, result in results:
        variation = result.config.variation
        row: dict[str, Any] = {
            "policy": policy.value,
            "episode": episode,
            "scenario": result.config.scenario,
            "seed": result.config.seed,
            "speed": variation.speed,
            "reaction": variation.reaction,
            "gesture_noise": variation.gesture_noise,
        }
        shifts = {block: (dx, dy) for block, dx, dy in variation.block_shifts}
        for block in blocks:
            dx, dy = shifts.get(block, (0.0, 0.0))
            row[f"{block}_dx"], row[f"{block}_dy"] = dx, dy
        row.update(result.metrics.to_dict())
        rows.append(row)
    return rows


def _csv_text(rows: Sequence[Mapping[str, Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(list(rows[0]))
    for row in rows:
        writer.writerow(["" if value is None else value for value in row.values()])
    return buffer.getvalue()


def _json_text(value: object) -> str:
    # allow_nan=False: a NaN metric is a bug to report, not a token to write into JSON.
    return json.dumps(value, indent=2, allow_nan=False) + "\n"


def _run_all(
    configs: Sequence[ScenarioConfig], runner: Runner, jobs: int, bar: tqdm[Any]
) -> list[ScenarioResult]:
    """Every config's result, in the order of ``configs`` whatever order they finish in."""
    if jobs == 1:
        results = []
        for config in configs:
            results.append(_run_one(runner, config))
            bar.update()
        return results
    done: dict[int, ScenarioResult] = {}
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures: dict[Future[ScenarioResult], int] = {
            pool.submit(_run_one, runner, config): i for i, config in enumerate(configs)
        }
        try:
            for future in as_completed(futures):
                done[futures[future]] = future.result()
                bar.update()
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return [done[i] for i in range(len(configs))]


class EpisodeError(RuntimeError):
    """An episode's runner raised: a failure of the runner, not a bad argument (the runner's
    exception is the cause)."""


def _run_one(runner: Runner, config: ScenarioConfig) -> ScenarioResult:
    try:
        return runner(config)
    except Exception as error:
        raise EpisodeError(
            f"{config.scenario} seed {config.seed} policy {config.policy.value} failed: "
            f"{type(error).__name__}: {error}"
        ) from error


def _check_result(config: ScenarioConfig, result: ScenarioResult) -> None:
    """Fail loudly if the runner played something else than the episode it was given."""
    asked = (config.scenario, config.seed, config.policy, config.variation)
    played = result.config
    if (played.scenario, played.seed, played.policy, played.variation) != asked:
        raise RuntimeError(
            f"the runner was asked for {config.scenario} seed {config.seed} policy "
            f"{config.policy.value} and returned a result for {played.scenario} seed "
            f"{played.seed} policy {played.policy.value} (or another variation)"
        )


def _check_jobs(jobs: int | None, runner: Runner) -> int:
    count = _check_count("jobs", jobs, 1) if jobs is not None else (os.cpu_count() or 1)
    if count > 1:
        try:
            pickle.dumps(runner)
        except Exception as error:
            raise ValueError(
                f"runner {runner!r} cannot be sent to worker processes ({error}); with "
                "jobs > 1 it must be a module-level function, or pass jobs=1"
            ) from None
    return count


def run_experiment(
    mode: str | Mode,
    episodes: int,
    seed: int,
    out_dir: str | os.PathLike[str],
    *,
    jobs: int | None = None,
    runner: Runner | None = None,
    progress: bool = True,
    hand: str = "model",
) -> ExperimentReport:
    """Play ``episodes`` random episodes of ``mode``'s scenario under every policy in
    :data:`POLICIES`, and write the files in :data:`FILES` into ``out_dir``.

    Args:
        mode: ``student``, ``peer`` or ``instructor`` (scenario fig4, fig5 or fig6).
        episodes: how many episodes (each played once per policy), >= 1.
        seed: the first episode's seed (see :func:`episode_configs`), >= 0.
        out_dir: the output directory, created if missing; files in :data:`FILES` already
            there are replaced, nothing else is touched.
        jobs: worker processes (default ``os.cpu_count()``); 1 plays the episodes in this
            process, more in a pool of "spawn" processes (``runner`` must then be picklable).
        runner: plays one episode (default :func:`default_runner`).
        progress: show a progress bar on stderr.
        hand: where the robot's hand samples come from (``model`` or ``tracker``).

    Returns:
        The report; its ``to_dict()`` is also written as ``summary.json``.

    Raises:
        ValueError: a bad argument (nothing is run and nothing is written).
        EpisodeError: the runner raised on an episode (nothing is written).
    """
    checked_mode = _check_mode(mode)
    _check_count("episodes", episodes, 1)
    _check_count("seed", seed, 0)
    out = Path(out_dir)
    _check_out_dir(out)
    play = default_runner() if runner is None else runner
    workers = min(_check_jobs(jobs, play), episodes * len(POLICIES))

    configs = [c for p in POLICIES for c in episode_configs(checked_mode, episodes, seed, p, hand)]
    description = f"{checked_mode.value} ({MODE_SCENARIOS[checked_mode]})"
    with tqdm(
        total=len(configs), desc=description, unit="episode", file=sys.stderr, disable=not progress
    ) as bar:
        flat = _run_all(configs, play, workers, bar)
    for config, result in zip(configs, flat, strict=True):
        _check_result(config, result)
    results = {p: tuple(flat[k * episodes : (k + 1) * episodes]) for k, p in enumerate(POLICIES)}
    summaries = {p: PolicySummary.of([r.metrics for r in results[p]]) for p in POLICIES}
    report = ExperimentReport(checked_mode, episodes, seed, out, summaries, results)
    _write_files(report)
    return report


def _write_files(report: ExperimentReport) -> None:
    """Write the tables, the summary and the plots (the text files are all rendered before
    any is written, so a metric that cannot be serialized leaves no partial table)."""
    from cobench.apps.experiments.plots import experiment_plots

    rows = episode_rows(report)
    texts = {
        "episodes.csv": _csv_text(rows),
        "episodes.json": _json_text(rows),
        "summary.json": _json_text(report.to_dict()),
    }
    report.out.mkdir(parents=True, exist_ok=True)
    for name, text in texts.items():
        (report.out / name).write_text(text, encoding="utf-8")
    experiment_plots(
        report.out,
        mode=report.mode.value,
        scenario=MODE_SCENARIOS[report.mode],
        metrics={p.value: [r.metrics for r in report.results[p]] for p in POLICIES},
    )
