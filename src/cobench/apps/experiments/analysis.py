"""From a study's episodes to what it found: the rows behind the tables, the paired
statistics per mode, one episode's timeline, the findings in words, and the breakdown by kind
of person.

Everything here is a function of the episodes' results and the study's seed, so the same
episodes give the same numbers, to the bit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cobench.apps.experiments.measures import Measure, measures_of, values_of
from cobench.apps.experiments.statistics import compare, mean_interval, paired_effect
from cobench.apps.experiments.studies import Cell, Study
from cobench.planning import Mode
from cobench.scenarios.registry import MODE_SCENARIOS

Result = Mapping[str, Any]
"""One episode's result, as ``cobench run --json`` prints it."""

SIGNIFICANT = 0.05
"""A paired difference whose Holm-adjusted p-value is below this is reported as a finding."""

COVARIATES: Mapping[Mode, tuple[str, ...]] = {
    Mode.STUDENT: ("speed", "reaction"),
    Mode.PEER: ("speed", "reaction", "person_compliance"),
    Mode.INSTRUCTOR: ("speed", "reaction", "person_p_learn"),
}
"""What the people of each mode are split by (at the median) to see where a difference lies."""

KEY_MEASURES: Mapping[Mode, tuple[str, ...]] = {
    Mode.STUDENT: ("followed_intent", "completion_time"),
    Mode.PEER: ("wasted_reaches", "completion_time"),
    Mode.INSTRUCTOR: ("take_up_time", "completed"),
}
"""The measures the breakdown by kind of person looks at, per mode."""


def episode_row(cell: Cell, episode: int, result: Result) -> dict[str, Any]:
    """One flat row of ``episodes.csv``: the cell, the episode, who the person was, and every
    metric."""
    variation = result["variation"]
    row: dict[str, Any] = {
        "mode": cell.mode.value,
        "cell": cell.name,
        "policy": cell.policy.value,
        "episode": episode,
        "scenario": result["scenario"],
        "seed": result["seed"],
        "hand": result["hand"],
        "speed": variation["speed"],
        "reaction": variation["reaction"],
        "gesture_noise": variation["gesture_noise"],
        "hesitation": variation["hesitation"],
    }
    for name, value in sorted(result.get("person", {}).items()):
        if isinstance(value, bool | int | float | str) or value is None:
            row[f"person_{name}"] = value
    row.update(result["metrics"])
    return row


def analyse(
    study: Study,
    results: Mapping[Cell, Sequence[Result]],
    *,
    episodes: int,
    seed: int,
    hand: str,
    command: str,
    people: str = "trail",
    resamples: int = 2000,
    participants: Sequence[Mapping[str, Any]] = (),
) -> dict[str, Any]:
    """The study's findings as one JSON-able object: what ``study.json`` holds and the report
    draws (every mode's table with intervals, paired effects and p-values, the values per
    episode, one timeline, the findings, the breakdown by kind of person, and the sessions
    of the study's participants at the browser as a population of their own)."""
    modes = []
    for index, mode in enumerate(study.modes):
        cells = [cell for cell in study.cells if cell.mode is mode]
        rows = {
            cell.name: [episode_row(cell, i, r) for i, r in enumerate(results[cell])]
            for cell in cells
        }
        measures = measures_of(mode)
        values = {name: {m.name: values_of(rows[name], m.name) for m in measures} for name in rows}
        rng = np.random.default_rng([seed, 7, index])
        comparison = compare(values, cells[0].name, rng, resamples=resamples).to_dict()
        modes.append(
            {
                "mode": mode.value,
                "scenario": MODE_SCENARIOS[mode],
                "reference": cells[0].name,
                "policies": list(rows),
                "metrics": [m.to_dict() for m in measures],
                "summary": comparison["summary"],
                "effects": comparison["effects"],
                "values": values,
                "timeline": _timeline(cells[0], results[cells[0]]),
                "findings": findings(cells[0].name, measures, comparison["effects"]),
                "population": by_person(mode, rows, cells[0].name, rng),
                "participants": people_at_the_browser(mode, measures, participants, rng),
            }
        )
    return {
        "title": study.title,
        "study": study.name,
        "command": command,
        "episodes": episodes,
        "seed": seed,
        "hand": hand,
        "people": people,
        "correction": "holm",
        "notes": [
            "Each cell played the same episodes: episode i has seed "
            f"{seed} + i and its person and table drawn from [{seed}, i].",
            "Intervals: 95 % bootstrap (BCa where defined); differences are the reference "
            "minus the other policy, paired by episode; p: Wilcoxon signed-rank, Holm-adjusted "
            "over every test of the mode.",
        ],
        "modes": modes,
    }


def _timeline(cell: Cell, results: Sequence[Result]) -> dict[str, Any] | None:
    """The reference's first completed episode (else its first), for the Gantt chart."""
    if not results:
        return None
    index = next((i for i, r in enumerate(results) if r["completed"]), 0)
    result = results[index]
    metrics = result["metrics"]
    horizon = metrics["completion_time"] if result["completed"] else result["sim_time"]
    return {
        "policy": cell.name,
        "seed": result["seed"],
        "horizon": horizon,
        "activities": [
            {**a, "end": min(a["end"], horizon)}
            for a in result.get("timeline", [])
            if a["start"] < horizon
        ],
    }


def _direction(measure: Measure, effect: Mapping[str, Any]) -> str | None:
    """``better``/``worse`` for the reference, given the effect of ``reference − other``:
    only when the whole interval lies on one side of 0 (the test is on ranks, the direction
    on the mean; where the interval straddles 0 they may disagree, so neither is said)."""
    if measure.better is None or effect["low"] <= 0 <= effect["high"]:
        return None
    lower = effect["difference"] < 0
    return "better" if lower == (measure.better == "lower") else "worse"


def findings(
    reference: str, measures: Sequence[Measure], effects: Mapping[str, Mapping[str, Any]]
) -> list[str]:
    """In words: where the reference differs from each other cell with an adjusted p below
    ``SIGNIFICANT`` (better, worse, or just different), and where it could not be told
    apart on the measures that have a better direction."""
    lines = []
    for other, by_measure in effects.items():
        told, untold = [], []
        for measure in measures:
            effect = by_measure.get(measure.name)
            if effect is None:
                continue
            if effect["p_adjusted"] is not None and effect["p_adjusted"] < SIGNIFICANT:
                verdict = _direction(measure, effect) or "different"
                told.append(
                    f"{verdict} on {measure.label} ({_number(effect['difference'])} "
                    f"[{_number(effect['low'])}, {_number(effect['high'])}]{_unit(measure)}, "
                    f"p_adj {effect['p_adjusted']:.3g})"
                )
            elif measure.better is not None:
                untold.append(measure.label)
        if not told:
            lines.append(f"{reference} against {other}: not told apart on any measure.")
            continue
        line = f"{reference} against {other}: " + "; ".join(told)
        if untold:
            line += f"; not told apart on {', '.join(untold)}"
        lines.append(line + ".")
    return lines


def _number(value: float) -> str:
    return f"{value:+.3g}"


def _unit(measure: Measure) -> str:
    return f" {measure.unit}" if measure.unit else ""


def by_person(
    mode: Mode,
    rows: Mapping[str, Sequence[Mapping[str, Any]]],
    reference: str,
    rng: np.random.Generator,
) -> list[dict[str, Any]]:
    """Where the reference's difference to each other cell lies among the people: the
    episodes split at the median of each covariate (speed, reaction, compliance, learning
    rate), the paired difference on each key measure within each half."""
    out = []
    base = rows[reference]
    for covariate in COVARIATES[mode]:
        values = [row.get(covariate) for row in base]
        numbers = [float(v) for v in values if isinstance(v, int | float) and math.isfinite(v)]
        if len(numbers) < 4:
            continue
        median = float(np.median(numbers))
        halves = {
            "low": [i for i, v in enumerate(values) if v is not None and v <= median],
            "high": [i for i, v in enumerate(values) if v is not None and v > median],
        }
        for other in rows:
            if other == reference:
                continue
            for measure in KEY_MEASURES[mode]:
                entry: dict[str, Any] = {
                    "covariate": covariate,
                    "median": median,
                    "other": other,
                    "measure": measure,
                }
                for half, members in halves.items():
                    ours = values_of([base[i] for i in members], measure)
                    theirs = values_of([rows[other][i] for i in members], measure)
                    effect = paired_effect(ours, theirs, rng, resamples=1000) if members else None
                    entry[half] = None if effect is None else effect.to_dict()
                out.append(entry)
    return out


def people_at_the_browser(
    mode: Mode,
    measures: Sequence[Measure],
    sessions: Sequence[Mapping[str, Any]],
    rng: np.random.Generator,
) -> dict[str, Any] | None:
    """The study's participant sessions of ``mode`` as their own population: how many, who
    (their anonymous ids) and each measure's mean with its interval (not paired: they did not
    play the simulated people's episodes); ``None`` without any."""
    kept = [s for s in sessions if s["result"]["mode"] == mode.value]
    if not kept:
        return None
    results = [s["result"] for s in kept]
    cell = Cell(mode)
    rows = [episode_row(cell, i, result) for i, result in enumerate(results)]
    summary = {}
    for measure in measures:
        interval = mean_interval(values_of(rows, measure.name), rng)
        summary[measure.name] = None if interval is None else interval.to_dict()
    return {
        "sessions": len(results),
        "participants": sorted({str(s["participant"]) for s in kept}),
        "summary": summary,
    }
