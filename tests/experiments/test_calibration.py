"""Pooling the intent policy's calibration over a study's episodes: counts add up, the
pooled bin means weigh each episode by its beliefs, and cells without intent have none."""

from __future__ import annotations

import pytest

from cobench.apps.experiments.calibration import calibration_markdown, pooled_calibration


def episode(brier: float, bins: list[tuple[float, int, float, float]]) -> dict[str, object]:
    return {
        "intent": {
            "brier": brier,
            "bins": [
                {"low": low, "high": low + 0.1, "count": n, "predicted": p, "observed": o}
                for low, n, p, o in bins
            ],
        }
    }


def test_bins_pool_by_belief_counts_and_the_brier_by_episode() -> None:
    found = pooled_calibration(
        [
            episode(0.2, [(0.0, 10, 0.05, 0.0), (0.9, 30, 0.95, 1.0)]),
            episode(0.4, [(0.0, 30, 0.09, 0.2)]),
        ]
    )
    assert found is not None
    assert found["episodes"] == 2
    assert found["brier"]["mean"] == pytest.approx(0.3)
    low, high = found["bins"]
    assert (low["count"], high["count"]) == (40, 30)
    assert low["predicted"] == pytest.approx((10 * 0.05 + 30 * 0.09) / 40)
    assert low["observed"] == pytest.approx(30 * 0.2 / 40)
    text = calibration_markdown({"peer intent": found})
    assert "Brier 0.300" in text
    assert "| 0.0 to 0.1 | 0.08 | 0.15 | 40 |" in text


def test_results_without_intent_have_no_calibration() -> None:
    assert pooled_calibration([{"metrics": {}}, {"intent": {"brier": None, "bins": []}}]) is None
    assert calibration_markdown({}) == ""
