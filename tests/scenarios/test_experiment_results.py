"""What the experiments must show, on the real scenarios."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cobench.apps.experiments.sweep import run_experiment

pytestmark = pytest.mark.slow


def test_peer_mode_has_at_most_half_the_conflicts_of_random_roles(tmp_path: Path) -> None:
    report = run_experiment("peer", 10, 0, tmp_path, jobs=2, progress=False).to_dict()
    social, random = report["metrics"], report["baselines"]["random"]
    assert social["completion_rate"] >= 0.9
    assert social["conflicts_mean"] <= 0.5 * random["conflicts_mean"]
    assert social["min_separation_min"] >= 0.05, "never within 5 cm of a moving arm"
    assert social["aborts_mean"] > 0.0, "it yields where a partner goes for its role"
    assert random["aborts_mean"] == 0.0, "without social force nothing makes it yield"
    assert json.loads((tmp_path / "summary.json").read_text()) == report
