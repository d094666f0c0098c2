"""``cobench study roles``: a robot whose mode follows the person's role, against the paper's
fixed mode (``docs/roles.md``).

Two comparisons, each paired episode by episode (the same seeds, people and tables under
both policies; 95 % bootstrap intervals and Holm-adjusted Wilcoxon p-values,
:func:`cobench.apps.experiments.statistics.compare`):

- the ``roles`` scenario, one person who learns a step, teaches one, then works alongside:
  does the robot follow (the phases it reached the answering mode in, and how fast), and
  does the team do better for it;
- the paper's scenarios (fig4, fig5, fig6), where the person keeps one role: how often the
  inference switches when it should not, and what that costs.

Episodes run in ``jobs`` worker processes; each is deterministic from its config.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cobench.apps.experiments.analysis import findings
from cobench.apps.experiments.engine import check_int, map_in_workers, output_folder
from cobench.apps.experiments.measures import TEAM, Measure, values_of
from cobench.apps.experiments.statistics import compare
from cobench.apps.experiments.tables import condition_rows
from cobench.scenarios.config import Policy, ScenarioConfig, Variation
from cobench.scenarios.episode import run_scenario

FIXED, INFERRED = "fixed mode", "inferred role"
"""The two conditions' names in the tables (the reference first)."""

POLICIES = {FIXED: Policy.SOCIAL, INFERRED: Policy.ROLES}

SCENARIOS = ("roles", "fig4", "fig5", "fig6")
"""The role-changing scenario first, then the paper's, where nobody changes role."""

FOLLOWING: tuple[Measure, ...] = (
    Measure("followed_share", "share of phases followed", "", "higher"),
)
"""What the roles scenario compares beyond the team's measures (the switch latency, a mean
over the switches made, is not paired: it is in the phase table)."""


def role_episode(scenario: str, episode: int, seed: int, policy: Policy) -> ScenarioConfig:
    """Episode ``episode`` of ``scenario``: seed ``seed + episode``, the person and table
    drawn from ``[seed, episode]`` as every study draws them."""
    variation = Variation.sample(np.random.default_rng([seed, episode]))
    return ScenarioConfig(scenario, seed=seed + episode, policy=policy, variation=variation)


def _play(arguments: tuple[str, int, int, str]) -> dict[str, Any]:
    scenario, episode, seed, condition = arguments
    result = run_scenario(role_episode(scenario, episode, seed, POLICIES[condition]))
    roles = dict(result.roles)
    row: dict[str, Any] = dict(result.metrics.to_dict())
    row["switches"] = len(roles.get("switches", ()))
    for name in ("phases_followed", "phases_counted", "mean_switch_latency"):
        row[name] = roles.get(name)
    counted = roles.get("phases_counted")
    row["followed_share"] = roles["phases_followed"] / counted if counted else None
    return {
        "scenario": scenario,
        "episode": episode,
        "condition": condition,
        "row": row,
        "phases": roles.get("phases", []),
        "switches": roles.get("switches", []),
        "events": len(result.events),
    }


def run_roles_study(
    out_dir: str | os.PathLike[str],
    *,
    episodes: int = 40,
    seed: int = 0,
    jobs: int | None = None,
) -> dict[str, Any]:
    """Play ``episodes`` episodes of every scenario under both conditions and write
    ``episodes.json``, ``study.json`` and ``results.md`` into ``out_dir``; returns
    ``study.json``'s object. ``ValueError`` (nothing played) on a bad argument."""
    check_int("episodes", episodes, 1)
    check_int("seed", seed, 0)
    if jobs is not None:
        check_int("jobs", jobs, 1)
    out = output_folder(out_dir)
    work = [(s, i, seed, c) for s in SCENARIOS for c in POLICIES for i in range(episodes)]
    played = map_in_workers(_play, work, jobs)
    analysis = analyse_roles(played, seed=seed, episodes=episodes)
    out.mkdir(parents=True, exist_ok=True)
    (out / "episodes.json").write_text(json.dumps(played, allow_nan=False), encoding="utf-8")
    (out / "study.json").write_text(json.dumps(analysis, allow_nan=False), encoding="utf-8")
    (out / "results.md").write_text(results_markdown(analysis), encoding="utf-8")
    return analysis


def analyse_roles(
    played: Sequence[Mapping[str, Any]], *, seed: int, episodes: int
) -> dict[str, Any]:
    """Per scenario, the paired comparison of the two conditions, how often the inferring
    robot switched, and in the roles scenario how it followed each phase."""
    rng = np.random.default_rng([seed, 17])
    scenarios = []
    for scenario in SCENARIOS:
        mine = [p for p in played if p["scenario"] == scenario]
        rows = {
            condition: [
                p["row"]
                for p in sorted(mine, key=lambda p: p["episode"])
                if p["condition"] == condition
            ]
            for condition in POLICIES
        }
        measures = TEAM + (FOLLOWING if scenario == "roles" else ())
        values = {c: {m.name: values_of(rows[c], m.name) for m in measures} for c in rows}
        comparison = compare(values, FIXED, rng).to_dict()
        inferred = rows[INFERRED]
        entry: dict[str, Any] = {
            "scenario": scenario,
            "metrics": [m.to_dict() for m in measures],
            "summary": comparison["summary"],
            "effects": comparison["effects"],
            "findings": findings(FIXED, measures, comparison["effects"]),
            "episodes_with_switches": sum(row["switches"] > 0 for row in inferred),
            "switches": sum(row["switches"] for row in inferred),
        }
        if scenario == "roles":
            entry["phases"] = _phase_table([p for p in mine if p["condition"] == INFERRED])
            entry["fixed_phases"] = _phase_table([p for p in mine if p["condition"] == FIXED])
        scenarios.append(entry)
    return {
        "study": "roles",
        "command": f"cobench study roles --episodes {episodes} --seed {seed}",
        "episodes": episodes,
        "seed": seed,
        "scenarios": scenarios,
    }


def _phase_table(played: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per phase of the person (its first stretch): how many episodes reached it, in how many
    the robot already ran the answering mode, switched to it, or never ran it, and the
    switches' latency, median and 90th percentile (s)."""
    table = []
    for phase in ("learn", "teach", "work"):
        seen = [q for p in played for q in p["phases"] if q["phase"] == phase and not q["resumed"]]
        latencies = [q["latency"] for q in seen if q["latency"]]
        table.append(
            {
                "phase": phase,
                "reached": len(seen),
                "already": sum(q["latency"] == 0 for q in seen),
                "switched": len(latencies),
                "not_followed": sum(q["latency"] is None for q in seen),
                "median_latency": float(np.median(latencies)) if latencies else None,
                "p90_latency": float(np.percentile(latencies, 90)) if latencies else None,
            }
        )
    return table


def results_markdown(analysis: Mapping[str, Any]) -> str:
    """The comparisons as markdown: per scenario a table of the two conditions' means with
    intervals and the findings; for the roles scenario how each phase was followed."""
    lines = [
        f"`{analysis['command']}`: {analysis['episodes']} episodes per scenario and condition, "
        f"paired ({FIXED}: the paper's planner in the scenario's mode; {INFERRED}: the roles "
        "policy).",
        "",
    ]
    for entry in analysis["scenarios"]:
        lines += [
            f"### {entry['scenario']}",
            "",
            f"The inferring robot switched mode {entry['switches']} times, in "
            f"{entry['episodes_with_switches']} of {analysis['episodes']} episodes.",
            "",
            *condition_rows(entry["summary"], entry["metrics"]),
        ]
        lines += ["", *(f"- {line}" for line in entry["findings"]), ""]
        for key, who in (("phases", INFERRED), ("fixed_phases", FIXED)):
            if key not in entry:
                continue
            lines += [
                f"Phases of the person, {who}:",
                "",
                "| phase | reached | already in the answering mode | switched to it | never in it "
                "| switch latency, median (s) | 90th percentile (s) |",
                "|---|---|---|---|---|---|---|",
            ]
            for row in entry[key]:
                median, p90 = row["median_latency"], row["p90_latency"]
                lines.append(
                    f"| {row['phase']} | {row['reached']} | {row['already']} | "
                    f"{row['switched']} | {row['not_followed']} | "
                    f"{'-' if median is None else f'{median:.2f}'} | "
                    f"{'-' if p90 is None else f'{p90:.2f}'} |"
                )
            lines.append("")
    return "\n".join(lines) + "\n"


__all__ = [
    "FIXED",
    "INFERRED",
    "analyse_roles",
    "results_markdown",
    "role_episode",
    "run_roles_study",
]
