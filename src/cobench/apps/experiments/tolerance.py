"""``cobench study tolerance``: sessions of fig5 episodes with one person each, played with
the peer's fixed thresholds and with thresholds learned from the person
(:mod:`cobench.scenarios.sessions`, ``docs/tolerance.md``), compared episode by episode.

Every session is played under both conditions (the same person, tables and seeds). The first
episode of a session is the same under both: nothing has been learned yet and the prior's
thresholds are the defaults. So the comparison pairs the later episodes: learned minus fixed,
with 95 % bootstrap intervals and Holm-adjusted Wilcoxon p-values
(:func:`cobench.apps.experiments.statistics.compare`). Sessions run in ``jobs`` worker
processes; each is deterministic from its seed, so where it ran does not change it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cobench.apps.experiments.analysis import findings
from cobench.apps.experiments.engine import check_int, map_in_workers, output_folder
from cobench.apps.experiments.measures import measures_of, values_of
from cobench.apps.experiments.statistics import compare
from cobench.apps.experiments.tables import condition_rows
from cobench.planning import Mode
from cobench.planning.tolerance import Outcome
from cobench.scenarios.sessions import play_session

FIXED, LEARNED = "fixed thresholds", "learned tolerance"
"""The two conditions' names in the tables (the reference first)."""


def _play(arguments: tuple[int, int, int, bool]) -> dict[str, Any]:
    seed, session, length, learned = arguments
    return play_session(seed, session, length, learned)


def run_tolerance_study(
    out_dir: str | os.PathLike[str],
    *,
    sessions: int = 40,
    length: int = 5,
    seed: int = 0,
    jobs: int | None = None,
) -> dict[str, Any]:
    """Play ``sessions`` sessions of ``length`` episodes under both conditions and write
    ``sessions.json`` (every episode), ``study.json`` (the comparison) and ``results.md``
    into ``out_dir``; returns ``study.json``'s object. ``ValueError`` (nothing played) on a
    bad argument."""
    check_int("sessions", sessions, 1)
    check_int("length", length, 2)
    check_int("seed", seed, 0)
    if jobs is not None:
        check_int("jobs", jobs, 1)
    out = output_folder(out_dir)
    work = [(seed, s, length, learned) for learned in (False, True) for s in range(sessions)]
    played = map_in_workers(_play, work, jobs)
    fixed = [s for s in played if not s["learned"]]
    learned = [s for s in played if s["learned"]]
    analysis = analyse_sessions(fixed, learned, seed=seed, length=length)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sessions.json").write_text(json.dumps(played, allow_nan=False), encoding="utf-8")
    (out / "study.json").write_text(json.dumps(analysis, allow_nan=False), encoding="utf-8")
    (out / "results.md").write_text(results_markdown(analysis), encoding="utf-8")
    return analysis


def analyse_sessions(
    fixed: Sequence[Mapping[str, Any]],
    learned: Sequence[Mapping[str, Any]],
    *,
    seed: int,
    length: int,
) -> dict[str, Any]:
    """The paired comparison of the two conditions over every episode after each session's
    first, and how the learned thresholds moved."""
    measures = measures_of(Mode.PEER)
    rows = {
        name: [episode["result"]["metrics"] for s in group for episode in s["episodes"][1:]]
        for name, group in ((FIXED, fixed), (LEARNED, learned))
    }
    values = {name: {m.name: values_of(rows[name], m.name) for m in measures} for name in rows}
    comparison = compare(values, FIXED, np.random.default_rng([seed, 13])).to_dict()
    thresholds = [e["abort_threshold"] for s in learned for e in s["episodes"][1:]]
    pairs = zip(
        (e for s in fixed for e in s["episodes"][1:]),
        (e for s in learned for e in s["episodes"][1:]),
        strict=True,
    )
    differing = sum(f["result"]["events"] != g["result"]["events"] for f, g in pairs)
    encounters = [o for s in learned for e in s["episodes"] for o in e["encounters"]]
    return {
        "study": "tolerance",
        "command": f"cobench study tolerance --sessions {len(fixed)} --length {length} "
        f"--seed {seed}",
        "sessions": len(fixed),
        "length": length,
        "seed": seed,
        "compared_episodes": len(rows[FIXED]),
        "differing_episodes": differing,
        "metrics": [m.to_dict() for m in measures],
        "summary": comparison["summary"],
        "effects": comparison["effects"],
        "findings": findings(FIXED, measures, comparison["effects"]),
        "learned_abort_threshold": {
            "min": min(thresholds),
            "max": max(thresholds),
            "mean": float(np.mean(thresholds)),
        },
        "encounters": {outcome.value: encounters.count(outcome.value) for outcome in Outcome},
    }


def results_markdown(analysis: Mapping[str, Any]) -> str:
    """The comparison as markdown: a table of the two conditions' means with intervals, the
    findings, and how far the thresholds moved."""
    lines = [
        f"`{analysis['command']}`: {analysis['sessions']} sessions of {analysis['length']} fig5 "
        f"episodes, each with one person; {analysis['compared_episodes']} later episodes "
        "compared, paired (the first of each session is the same under both); "
        f"{analysis['differing_episodes']} of them played differently.",
        "",
        *condition_rows(analysis["summary"], analysis["metrics"]),
    ]
    lines += ["", *(f"- {line}" for line in analysis["findings"]), ""]
    moved = analysis["learned_abort_threshold"]
    seen = analysis["encounters"]
    lines.append(
        f"The learned abort threshold ranged {moved['min']:.3f} to {moved['max']:.3f} (mean "
        f"{moved['mean']:.3f}, fixed 0.300), from the encounters the robot saw: "
        f"{seen['yield']} yields, {seen['intrusion']} intrusions, {seen['gave_way']} in which "
        "it gave way."
    )
    return "\n".join(lines) + "\n"


__all__ = ["FIXED", "LEARNED", "analyse_sessions", "results_markdown", "run_tolerance_study"]
