"""Running a study: every cell's episodes through the engine (local processes or a Dask
cluster, resumable), then the analysis, and the files a researcher keeps.

Into its output folder a study writes ``episodes/`` (one JSON file per episode, written as it
finishes: an interrupted study resumes from them), ``episodes.csv`` and ``episodes.json`` (one
row per episode), ``study.json`` (the tables, paired effects, findings), ``results.md`` (the
tables as Markdown, the command above them), ``calibration.json`` when a cell's policy infers
the person's intent (how well its beliefs matched), and, when asked, ``report.html``.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from cobench.apps.experiments.analysis import analyse as analyse_study
from cobench.apps.experiments.analysis import episode_row
from cobench.apps.experiments.calibration import calibration_markdown, pooled_calibration
from cobench.apps.experiments.engine import (
    EpisodeJob,
    Play,
    check_int,
    play_summary,
    run_jobs,
)
from cobench.apps.experiments.participants import participant_results
from cobench.apps.experiments.studies import Cell, Study
from cobench.apps.experiments.tables import results_markdown
from cobench.paths import file_in_the_way
from cobench.scenarios.config import ARM_READINGS, HAND_SOURCES, ScenarioConfig, Variation
from cobench.scenarios.registry import MODE_SCENARIOS

STORE = "episodes"
"""The folder (under a study's output) of its per-episode results."""


def episode_config(
    cell: Cell, episode: int, seed: int, hand: str, people: str = "trail"
) -> ScenarioConfig:
    """Episode ``episode`` of ``cell``: seed ``seed + episode``, the person and table drawn
    from ``[seed, episode]`` (neither depends on the cell, so every cell plays the same
    episodes, and adding episodes does not change the first ones); ``people``: how the
    people read a moving arm (:data:`~cobench.scenarios.config.ARM_READINGS`), the same
    people either way."""
    if people not in ARM_READINGS:
        raise ValueError(f"people must be one of {ARM_READINGS}, got {people!r}")
    variation = Variation.sample(np.random.default_rng([seed, episode]))
    return ScenarioConfig(
        MODE_SCENARIOS[cell.mode],
        seed=seed + episode,
        policy=cell.policy,
        variation=replace(variation, projects_arm=people == "projection"),
        reading=cell.reading,
        hand=hand,
    )


@dataclass(frozen=True, slots=True)
class StudyOutcome:
    """What a study found and where it put it.

    Attributes:
        study: what was played.
        out: the output folder.
        analysis: the object ``study.json`` holds.
        results: per cell, its episodes' results in episode order.
    """

    study: Study
    out: Path
    analysis: Mapping[str, Any]
    results: Mapping[Cell, tuple[Mapping[str, Any], ...]]

    def mode(self, mode: str) -> Mapping[str, Any]:
        """The analysis of one mode (``student``, ``peer``, ``instructor``)."""
        for entry in self.analysis["modes"]:
            if entry["mode"] == mode:
                return entry  # type: ignore[no-any-return]
        raise KeyError(mode)


def run_study(
    study: Study,
    out_dir: str | os.PathLike[str],
    *,
    episodes: int | None = None,
    seed: int = 0,
    jobs: int | None = None,
    cluster: str | None = None,
    progress: bool = True,
    hand: str = "model",
    people: str = "trail",
    report: bool = False,
    play: Play = play_summary,
    command: str = "",
    participants: Path | None = None,
) -> StudyOutcome:
    """Play ``study`` (``episodes`` per cell, default the study's) and write its files.

    Episodes already in ``out_dir/episodes`` (an interrupted run of the same study) are not
    played again. The sessions of the study's participants at the browser (kept under the
    data directory, or under ``participants`` as root) are shown beside the simulated
    people. ``people``: how the simulated people read a moving arm (``trail`` or
    ``projection``, :data:`~cobench.scenarios.config.ARM_READINGS`). ``jobs`` local worker
    processes (default one per core), or the Dask
    scheduler at ``cluster``.

    Raises:
        ValueError: a bad argument (nothing is played).
        engine errors: see :func:`cobench.apps.experiments.engine.run_jobs`.
    """
    count = study.episodes if episodes is None else check_int("episodes", episodes, 1)
    check_int("seed", seed, 0)
    if jobs is not None:
        check_int("jobs", jobs, 1)
    if hand not in HAND_SOURCES:
        raise ValueError(f"hand must be one of {HAND_SOURCES}, got {hand!r}")
    if people not in ARM_READINGS:
        raise ValueError(f"people must be one of {ARM_READINGS}, got {people!r}")
    out = Path(out_dir)
    blocking = file_in_the_way(out)
    if blocking is not None:
        raise ValueError(f"{blocking} is a file; expected a directory for the study's output")
    planned = [
        (cell, EpisodeJob(cell.key(i), episode_config(cell, i, seed, hand, people)))
        for cell in study.cells
        for i in range(count)
    ]
    stored = run_jobs(
        [job for _, job in planned],
        out / STORE,
        play,
        cluster=cluster,
        workers=jobs,
        progress=progress,
        description=f"study {study.name}",
    )
    results = {
        cell: tuple(stored[job.key] for c, job in planned if c == cell) for cell in study.cells
    }
    shown = command or f"cobench study {study.name} --episodes {count} --seed {seed}"
    sessions = participant_results(study.name, participants)
    analysis = analyse_study(
        study,
        results,
        episodes=count,
        seed=seed,
        hand=hand,
        people=people,
        command=shown,
        participants=sessions,
    )
    _write(out, study, results, analysis, report)
    return StudyOutcome(study, out, analysis, results)


def _write(
    out: Path,
    study: Study,
    results: Mapping[Cell, Sequence[Mapping[str, Any]]],
    analysis: Mapping[str, Any],
    report: bool,
) -> None:
    """The tables, the analysis and (if asked) the report, each rendered before any is
    written. The intent's calibration is pooled here rather than in the analysis: only
    these files show it (``study.json`` does not hold it)."""
    # Imported here: only a study with a report needs the module, and every ``cobench``
    # command's start (whose parser imports this one) would otherwise pay for reading it.
    from cobench.apps.experiments.report import render_report

    rows = [episode_row(cell, i, r) for cell in study.cells for i, r in enumerate(results[cell])]
    calibrations = {
        f"{cell.mode.value} {cell.name}": found
        for cell in study.cells
        if (found := pooled_calibration(results[cell], seed=analysis["seed"])) is not None
    }
    texts = {
        "episodes.csv": _csv(rows),
        "episodes.json": _json(rows),
        "study.json": _json(analysis),
        "results.md": results_markdown(analysis) + calibration_markdown(calibrations),
    }
    if calibrations:
        texts["calibration.json"] = _json(calibrations)
    if report:
        texts["report.html"] = render_report(analysis)
    out.mkdir(parents=True, exist_ok=True)
    for name, text in texts.items():
        (out / name).write_text(text, encoding="utf-8")


def _csv(rows: Sequence[Mapping[str, Any]]) -> str:
    columns = list(dict.fromkeys(key for row in rows for key in row))
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow(["" if row.get(c) is None else row.get(c) for c in columns])
    return buffer.getvalue()


def _json(value: object) -> str:
    # allow_nan=False: a NaN is a bug to report, not a token to write into JSON.
    return json.dumps(value, indent=2, allow_nan=False) + "\n"
