"""``cobench study tolerance``: sessions with one person each under fixed and learned
thresholds, compared episode by episode after each session's first."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cobench.apps import cli
from cobench.apps.experiments.tolerance import FIXED, LEARNED, run_tolerance_study


def test_a_small_study_writes_its_files_and_compares_the_later_episodes(tmp_path: Path) -> None:
    analysis = run_tolerance_study(tmp_path / "out", sessions=2, length=2, seed=3, jobs=1)
    assert analysis == json.loads((tmp_path / "out" / "study.json").read_text())
    played = json.loads((tmp_path / "out" / "sessions.json").read_text())
    assert sorted((s["session"], s["learned"]) for s in played) == [
        (0, False), (0, True), (1, False), (1, True),
    ]  # fmt: skip
    assert analysis["compared_episodes"] == 2, "one later episode per session"
    by = {(s["session"], s["learned"]): s["episodes"][1]["result"]["events"] for s in played}
    assert analysis["differing_episodes"] == sum(by[(k, False)] != by[(k, True)] for k in (0, 1))
    assert list(analysis["summary"]) == [FIXED, LEARNED]
    assert set(analysis["effects"]) == {LEARNED}
    assert analysis["command"] == "cobench study tolerance --sessions 2 --length 2 --seed 3"
    results = (tmp_path / "out" / "results.md").read_text()
    assert f"| {LEARNED} |" in results
    assert "learned abort threshold ranged" in results


def test_the_command_line_plays_it_and_refuses_what_does_not_apply(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "tolerance"
    argv = ["study", "tolerance", "--sessions", "1", "--length", "2", "--jobs", "1"]
    assert cli.main([*argv, "--out", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads((out / "study.json").read_text())
    assert cli.main([*argv, "--episodes", "3", "--out", str(tmp_path / "x")]) == 2
    assert "--episodes do not apply" in capsys.readouterr().err
    assert not (tmp_path / "x").exists(), "nothing played"
    assert cli.main(["study", "smoke", "--sessions", "3", "--out", str(tmp_path / "y")]) == 2
    assert "apply to the tolerance study only" in capsys.readouterr().err
    assert cli.main([*argv[:2], "--length", "1", "--out", str(tmp_path / "z")]) == 2
    assert "length must be" in capsys.readouterr().err
    assert not (tmp_path / "z").exists()
