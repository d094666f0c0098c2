"""``cobench eval tracker --fit``: the tracker's frames fitted into the episodes' hand model."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from cobench.apps.cli.parser import main as cli_main
from cobench.apps.experiments import eval_tracker
from cobench.scenarios.hand_model import HandModelFit, load_hand_model


def short_scenarios() -> tuple[eval_tracker.Scenario, ...]:
    by_name = {s.name: s for s in eval_tracker.SCENARIOS}
    return (
        replace(by_name["pointing"], duration=0.45),
        replace(by_name["no hand"], duration=0.15),
    )


def test_fit_command_writes_the_fit_of_every_seeds_frames(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(eval_tracker, "SCENARIOS", short_scenarios())
    path = tmp_path / "hand_model.json"
    assert cli_main(["eval", "tracker", "--seeds", "3", "4", "--fit", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["seed"] for r in out["reports"]] == [3, 4]
    fit = load_hand_model(path)
    assert HandModelFit.from_dict(out["fit"]) == fit
    visible = sum(r["overall"]["visible_frames"] for r in out["reports"])
    assert fit.frames == visible == 2 * 15  # 15 frames of the hand a seed; "no hand" is none
    assert fit.detected == fit.frames
    assert fit.miss_probability == 0.0
    assert fit.frame_period == eval_tracker.FRAME_PERIOD
    assert fit.sequences == tuple(
        f"seed {seed}: {name}" for seed in (3, 4) for name in ("pointing", "no hand")
    )
    assert fit.command == f"cobench eval tracker --seeds 3 4 --fit {path}"
    assert max(abs(v) for v in fit.error_mean) < 0.01


def test_fit_command_prints_the_fit_and_refuses_a_missing_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(eval_tracker, "SCENARIOS", short_scenarios()[:1])
    path = tmp_path / "fit.json"
    assert cli_main(["eval", "tracker", "--seeds", "0", "--fit", str(path)]) == 0
    text = capsys.readouterr().out
    assert "hand model: 15 frames with the hand in view (15 detected) at 30 ms" in text
    assert f"written to {path}" in text
    missing = tmp_path / "nowhere" / "fit.json"
    assert cli_main(["eval", "tracker", "--fit", str(missing)]) == 2
    assert "no folder" in capsys.readouterr().err
    assert not missing.parent.exists()


def test_frame_record_becomes_a_measurement() -> None:
    record = eval_tracker.FrameRecord(
        "reaches", 1.5, (0.1, 0.2, 0.1), 400, (0.11, 0.2, 0.1), 0.9, False, 0.002
    )
    m = record.measurement("seed 0: reaches")
    assert (m.sequence, m.t, m.truth, m.detected, m.processing) == (
        "seed 0: reaches",
        1.5,
        (0.1, 0.2, 0.1),
        (0.11, 0.2, 0.1),
        0.002,
    )
