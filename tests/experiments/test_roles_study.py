"""``cobench study roles``: the robot's mode fixed and inferred, paired episode by episode, in
the roles scenario and the paper's three."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cobench.apps import cli
from cobench.apps.experiments.roles import FIXED, INFERRED, SCENARIOS, run_roles_study


@pytest.mark.slow
def test_a_small_study_writes_its_files_and_pairs_the_conditions(tmp_path: Path) -> None:
    analysis = run_roles_study(tmp_path / "out", episodes=1, seed=2, jobs=2)
    assert analysis == json.loads((tmp_path / "out" / "study.json").read_text())
    played = json.loads((tmp_path / "out" / "episodes.json").read_text())
    assert sorted((p["scenario"], p["condition"]) for p in played) == sorted(
        (s, c) for s in SCENARIOS for c in (FIXED, INFERRED)
    )
    assert [entry["scenario"] for entry in analysis["scenarios"]] == list(SCENARIOS)
    roles = analysis["scenarios"][0]
    assert list(roles["summary"]) == [FIXED, INFERRED]
    assert "followed_share" in roles["summary"][INFERRED]
    assert [row["phase"] for row in roles["phases"]] == ["learn", "teach", "work"]
    for row in roles["phases"]:
        assert row["already"] + row["switched"] + row["not_followed"] == row["reached"]
    inferred = next(p for p in played if p["scenario"] == "roles" and p["condition"] == INFERRED)
    assert roles["switches"] == inferred["row"]["switches"] == len(inferred["switches"])
    assert analysis["command"] == "cobench study roles --episodes 1 --seed 2"
    results = (tmp_path / "out" / "results.md").read_text()
    assert "### roles" in results
    assert "### fig6" in results
    assert f"Phases of the person, {INFERRED}:" in results


def test_the_command_line_refuses_what_does_not_apply(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "x"
    assert cli.main(["study", "roles", "--sessions", "2", "--out", str(out)]) == 2
    assert "--sessions do not apply" in capsys.readouterr().err
    assert cli.main(["study", "roles", "--episodes", "0", "--out", str(out)]) == 2
    assert "episodes must be" in capsys.readouterr().err
    assert not out.exists(), "nothing played"
