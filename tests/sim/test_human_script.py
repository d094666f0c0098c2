"""Human scripts as data: parsing, validation, files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cobench.sim.human import Action, HumanScript, ScriptError, SimulatedHuman
from cobench.sim.workbench import Workbench

SCRIPT = {
    "name": "push then point",
    "timing_noise": 0.0,
    "actions": [
        {"action": "reach", "target": [0.1, -0.2, 0.15], "duration": 1.0},
        {"action": "pause", "duration": 0.5},
        {"action": "push", "block": "blue_block", "to": [-0.05, 0.02], "duration": 3.0},
        {"action": "point", "target": [-0.38, 0.04], "duration": 1.0, "label": "red"},
        {"action": "pick", "block": "red_block", "duration": 1.5},
        {"action": "place", "to": [-0.075, 0.02], "duration": 2.0},
    ],
}


def test_a_script_reads_from_yaml_and_json_alike(tmp_path: Path) -> None:
    (tmp_path / "s.json").write_text(json.dumps(SCRIPT))
    import yaml

    (tmp_path / "s.yaml").write_text(yaml.safe_dump(SCRIPT))
    a = HumanScript.from_file(tmp_path / "s.json")
    b = HumanScript.from_file(tmp_path / "s.yaml")
    assert a == b
    assert [x.kind for x in a.actions] == ["reach", "pause", "push", "point", "pick", "place"]
    assert a.nominal_duration == 9.0
    assert a.actions[3].label == "red"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"action": "dance", "duration": 1.0}, "unknown action"),
        ({"action": "reach", "target": [0.1, 0.2], "duration": 1.0}, "target must be 3"),
        ({"action": "point", "duration": 1.0}, "target must be 2"),
        ({"action": "push", "block": "purple_block", "to": [0, 0]}, "block must be one of"),
        ({"action": "pick", "duration": 1.0}, "block must be one of"),
        ({"action": "pause", "duration": 0}, "duration must be > 0"),
        ({"action": "pause", "duration": 1, "speed": 2}, "unknown field"),
        ({"action": "place", "to": [0, float("nan")]}, "to must be 2 or 3 finite"),
        ({"duration": 1.0}, "must be a mapping with 'action'"),
    ],
)
def test_a_bad_action_is_refused_naming_its_index(change: dict, message: str) -> None:
    data = {"actions": [SCRIPT["actions"][0], change]}
    with pytest.raises(ScriptError, match=message) as caught:
        HumanScript.from_dict(data, source="study.yaml")
    assert "study.yaml" in str(caught.value)
    if "action" in change:
        assert "actions[1]" in str(caught.value)


def test_empty_scripts_and_bad_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ScriptError, match="at least one action"):
        HumanScript.from_dict({"actions": []})
    with pytest.raises(ScriptError, match="list under 'actions'"):
        HumanScript.from_dict({"steps": []})
    bad = tmp_path / "bad.yaml"
    bad.write_text("actions: [unclosed")
    with pytest.raises(ScriptError, match=r"bad\.yaml"):
        HumanScript.from_file(bad)
    with pytest.raises(ScriptError, match="duration"):
        Action("pause", duration=-1.0)


def test_a_gesture_sweeps_back_and_forth_through_its_target() -> None:
    """``gesture`` sweeps the hand back and forth through its target, along the line from the
    hand."""
    from cobench.sim.human import GESTURE_AMPLITUDE

    bench = Workbench(seed=0)
    target = (0.2, 0.0, 0.2)
    script = HumanScript.from_dict(
        {
            "actions": [
                {"action": "reach", "target": [0.2, -0.05, 0.2], "duration": 1.0},
                {"action": "gesture", "target": list(target), "duration": 1.4},
            ],
            "target_noise": 0.0,
        }
    )
    human = SimulatedHuman(bench, script, np.random.default_rng(0))
    ys = []
    while not human.finished:
        bench.step(0.01)
        human.update()
        if bench.time > 1.0:
            ys.append(bench.hand_position()[1])
    assert max(ys) == pytest.approx(GESTURE_AMPLITUDE, abs=0.005)
    assert min(ys) == pytest.approx(-GESTURE_AMPLITUDE, abs=0.005)
    assert bench.hand_position()[0] == pytest.approx(0.2, abs=1e-6), "along the line only"
    with pytest.raises(ScriptError, match="target must be 2 or 3"):
        HumanScript.from_dict({"actions": [{"action": "gesture", "target": [0.1]}]})
