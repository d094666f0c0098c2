"""A study's tables as text: Markdown for a README or a paper's draft (``results.md``), and a
short table for a person at a terminal.

Every number is the mean over episodes with its 95 % bootstrap interval; ``†`` marks a cell
whose paired difference to the reference has a Holm-adjusted p below 0.05.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from cobench.apps.experiments.analysis import SIGNIFICANT


def _figure(value: float, unit: str) -> str:
    if unit == "%":
        return f"{value:.0f}"
    if unit == "m":
        return f"{100 * value:.1f}"  # cm reads better
    return f"{value:.2f}" if abs(value) < 10 else f"{value:.1f}"


def _heading(metric: Mapping[str, Any]) -> str:
    unit = {"m": "cm", "": ""}.get(metric["unit"], metric["unit"])
    return f"{metric['label']} ({unit})" if unit else str(metric["label"])


def _cell(mode: Mapping[str, Any], policy: str, metric: Mapping[str, Any]) -> str:
    name, unit = metric["name"], metric["unit"]
    summary = mode["summary"][policy][name]
    if summary is None:
        return "-"
    if name == "completed":
        text = f"{round(summary['mean'] * summary['n'])}/{summary['n']}"
    else:
        text = (
            f"{_figure(summary['mean'], unit)} "
            f"[{_figure(summary['low'], unit)}, {_figure(summary['high'], unit)}]"
        )
    effect = mode["effects"].get(policy, {}).get(name)
    adjusted = None if effect is None else effect["p_adjusted"]
    if adjusted is not None and adjusted < SIGNIFICANT:
        text += " †"
    return text


def results_markdown(analysis: Mapping[str, Any]) -> str:
    """Every mode's table, the command that produced them above, the findings below."""
    lines = [
        f"Produced by `{analysis['command']}` (hand samples from the {analysis['hand']}; "
        f"{analysis['episodes']} episodes a cell, the same episodes for every cell).",
        "",
        "Mean over episodes [95 % bootstrap interval]; † the paired difference to the "
        "paper's planner (social) has a Holm-adjusted Wilcoxon p < 0.05; separations in cm.",
    ]
    for mode in analysis["modes"]:
        metrics = mode["metrics"]
        lines += ["", f"**{mode['mode']} ({mode['scenario']})**", ""]
        lines.append("| policy | " + " | ".join(_heading(m) for m in metrics) + " |")
        lines.append("|---" * (len(metrics) + 1) + "|")
        for policy in mode["policies"]:
            cells = " | ".join(_cell(mode, policy, m) for m in metrics)
            lines.append(f"| {policy} | {cells} |")
        lines.append("")
        lines += [f"- {finding}" for finding in mode["findings"]]
    return "\n".join(lines) + "\n"


def terminal_table(mode: Mapping[str, Any], width: int = 14) -> str:
    """One mode's table, policies as rows, for a terminal."""
    metrics = [m for m in mode["metrics"] if m["name"] != "aborts"]
    header = f"{'policy':<18}" + "".join(f"{m['label'][:width]:>{width + 1}}" for m in metrics)
    rows = [header]
    for policy in mode["policies"]:
        values = []
        for metric in metrics:
            summary = mode["summary"][policy][metric["name"]]
            if summary is None:
                values.append("-")
            elif metric["name"] == "completed":
                values.append(f"{round(summary['mean'] * summary['n'])}/{summary['n']}")
            else:
                values.append(_figure(summary["mean"], metric["unit"]))
        rows.append(f"{policy[:18]:<18}" + "".join(f"{v:>{width + 1}}" for v in values))
    return "\n".join(rows)


def condition_rows(
    summary: Mapping[str, Mapping[str, Any]], metrics: Sequence[Mapping[str, Any]]
) -> list[str]:
    """A Markdown table of two or more conditions: one row each, the mean of every metric
    with its 95 % interval (``-`` where there is none)."""
    names = [metric["name"] for metric in metrics]
    lines = [
        "| condition | " + " | ".join(str(metric["label"]) for metric in metrics) + " |",
        "|---|" + "---|" * len(names),
    ]
    for condition, by_metric in summary.items():
        cells = []
        for name in names:
            found = by_metric.get(name)
            if not found or found.get("mean") is None:
                cells.append("-")
            else:
                cells.append(f"{found['mean']:.3g} [{found['low']:.3g}, {found['high']:.3g}]")
        lines.append(f"| {condition} | " + " | ".join(cells) + " |")
    return lines
