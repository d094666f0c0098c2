"""How well a policy's inferred intent matched the simulated people's true one, pooled over a
study's episodes: the mean Brier score per episode with its bootstrap interval, and the
reliability table (predicted probability against how often it came true, per bin), which is
a reliability diagram's points.

Only cells whose episodes carry an ``intent`` entry (the intent policy's) have one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cobench.apps.experiments.statistics import mean_interval


def pooled_calibration(
    results: Sequence[Mapping[str, Any]], seed: int = 0
) -> dict[str, Any] | None:
    """The calibration of ``results`` (episode result dicts), or ``None`` if none has one;
    ``seed`` (the study's) seeds the Brier score's bootstrap."""
    scored = [r["intent"] for r in results if r.get("intent", {}).get("brier") is not None]
    if not scored:
        return None
    brier = mean_interval([s["brier"] for s in scored], np.random.default_rng([seed, 7]))
    assert brier is not None  # every scored episode has a Brier score
    # Per bin: the beliefs, and the sums of their predicted and observed values.
    pooled: dict[tuple[float, float], list[float]] = {}
    for entry in scored:
        for b in entry["bins"]:
            sums = pooled.setdefault((b["low"], b["high"]), [0, 0.0, 0.0])
            sums[0] += b["count"]
            sums[1] += b["predicted"] * b["count"]
            sums[2] += b["observed"] * b["count"]
    bins = [
        {
            "low": low,
            "high": high,
            "count": int(count),
            "predicted": predicted / count,
            "observed": observed / count,
        }
        for (low, high), (count, predicted, observed) in sorted(pooled.items())
    ]
    return {
        "episodes": len(scored),
        "brier": {"mean": brier.mean, "low": brier.low, "high": brier.high},
        "bins": bins,
    }


def calibration_markdown(calibrations: Mapping[str, Mapping[str, Any]]) -> str:
    """The calibrations by cell name as a markdown section ("" if there are none)."""
    if not calibrations:
        return ""
    lines = [
        "",
        "**Calibration of the inferred intent** (Brier score per episode, 0 is certain and "
        "right, 0.67 a uniform guess over two roles and none; per bin of predicted "
        "probability, how often the hypothesis was true)",
        "",
    ]
    for name, found in calibrations.items():
        brier = found["brier"]
        lines.append(
            f"- {name}: Brier {brier['mean']:.3f} [{brier['low']:.3f}, {brier['high']:.3f}] over "
            f"{found['episodes']} episodes"
        )
        lines.append("")
        lines.append("| predicted | mean predicted | observed | beliefs |")
        lines.append("|---|---|---|---|")
        for b in found["bins"]:
            lines.append(
                f"| {b['low']:.1f} to {b['high']:.1f} | {b['predicted']:.2f} | {b['observed']:.2f} "
                f"| {b['count']} |"
            )
        lines.append("")
    return "\n".join(lines)
