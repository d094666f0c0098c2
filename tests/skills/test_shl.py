"""The lab's ``.skill`` format: all 26 real files import and round-trip exactly; broken files
fail naming the file and the field; export of skills trained or made here."""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from labdata import EXPECTED_FILES, FILES, LAB_SKILLS, lab

from cobench.robot.kinematics import tcp_position
from cobench.skills.model import Skill, SkillError, SkillState, Transition, reinforce
from cobench.skills.shl import (
    DEFAULT_PREFIX_MAP,
    check_prefix_map,
    dumps_shl,
    export_shl,
    feature_to_sensor,
    import_shl,
    parse_shl,
    sensor_to_feature,
    shl_document,
)


def lab_file(path: Path | None) -> Path:
    """``path``, or a failure saying where the data should be (never a skip)."""
    if path is None:
        pytest.fail(f"the lab's skill files are missing: expected {EXPECTED_FILES} in {LAB_SKILLS}")
    return path


FILE_PARAMS = [pytest.param(p, id=p.stem) for p in FILES] or [pytest.param(None, id="missing")]
JOINTS = [f"left_arm_joint_{k}" for k in range(1, 6)]


def test_the_lab_files_are_all_there() -> None:
    assert LAB_SKILLS.is_dir(), f"missing {LAB_SKILLS}"
    assert len(FILES) == EXPECTED_FILES, [p.name for p in FILES]


@pytest.mark.parametrize("path", FILE_PARAMS)
def test_every_lab_file_imports(path: Path | None) -> None:
    path = lab_file(path)
    document = json.loads(path.read_text(encoding="utf-8"))
    skill = import_shl(path)
    graph = document["StateGraph"]
    assert skill.name == document["name"] == path.stem
    assert skill.features == tuple(sensor_to_feature(s) for s in document["SensorList"]), (
        "SensorList order is kept"
    )
    assert all(f.startswith("left_arm_") for f in skill.features)
    assert list(skill.states) == [s["Hash"] for s in graph["InternalStates"]]
    assert skill.initiate_states == tuple(graph["InitiateStates"])
    assert set(skill.goal_states) == set(graph["TrainedGoalStates"]) | set(graph["GoalStates"])
    expected_edges = [
        (s["Hash"], t["Target"], float(t["Frequency"]), group["Action"])
        for s in graph["InternalStates"]
        for group in s["Transitions"]
        for t in group["Targets"]
    ]
    assert [(e.source, e.target, e.count, e.action) for e in skill.transitions] == expected_edges
    for raw in graph["InternalStates"]:
        state = skill.states[raw["Hash"]]
        assert list(state.values.values()) == list(raw["RobotVector"].values())
        has_arm = all(j in state.values for j in JOINTS)
        assert (state.end_effector is not None) == has_arm
    route = skill.path()
    assert route[0] in skill.initiate_states
    assert skill.is_goal(route[-1]), "every lab skill reaches its goal"


@pytest.mark.parametrize("path", FILE_PARAMS)
def test_every_lab_file_round_trips_exactly(path: Path | None, tmp_path: Path) -> None:
    path = lab_file(path)
    original = path.read_text(encoding="utf-8")
    skill = import_shl(path)
    out = export_shl(skill, tmp_path / path.name)
    exported = out.read_text(encoding="utf-8")
    assert json.loads(exported) == json.loads(original)
    assert exported == original, "byte for byte"
    again = import_shl(out)
    assert again == skill
    assert again.features == skill.features
    assert again.transitions == skill.transitions
    assert [s.values for s in again.states.values()] == [s.values for s in skill.states.values()]


def test_end_effector_is_forward_kinematics_on_the_workbench() -> None:
    from cobench.sim.reach import base_pose

    skill = import_shl(lab("LeftPickup.skill"))
    for state in skill.states.values():
        q = [state.values[j] for j in JOINTS]
        assert state.end_effector is not None
        world = tcp_position(q, base=base_pose("left_arm"))
        np.testing.assert_allclose(state.end_effector, world, atol=1e-12)
    right = import_shl(lab("LeftPickup.skill"), {"GLaDOS": "right_arm"})
    first = next(iter(right.states.values()))
    q = [first.values[f"right_arm_joint_{k}"] for k in range(1, 6)]
    np.testing.assert_allclose(first.end_effector, tcp_position(q, base=base_pose("right_arm")))


def test_bases_choose_the_frame() -> None:
    path = lab("ReadyPosition.skill")
    skill = import_shl(path, bases={"left_arm": np.eye(4)})
    (state,) = skill.states.values()
    np.testing.assert_allclose(state.end_effector, tcp_position([state.values[j] for j in JOINTS]))
    nowhere = import_shl(path, bases={})
    assert all(s.end_effector is None for s in nowhere.states.values())


def test_skills_without_all_five_joints_have_no_end_effector() -> None:
    for name in ("GripperTest", "ScrewIn"):
        skill = import_shl(lab(f"{name}.skill"))
        assert all(s.end_effector is None for s in skill.states.values())


def test_a_prefix_map_picks_the_arm() -> None:
    path = lab("LeftPickup.skill")
    skill = import_shl(path, {"GLaDOS": "right_arm"})
    assert skill.features[:3] == ("right_arm_finger_l", "right_arm_finger_r", "right_arm_joint_1")
    # export defaults to the map the skill came in with
    assert dumps_shl(skill) == path.read_text(encoding="utf-8")
    with pytest.raises(SkillError, match="feature 'right_arm_finger_l' has no lab sensor name"):
        dumps_shl(skill, DEFAULT_PREFIX_MAP)


def test_goal_lists_are_kept_apart() -> None:
    path = lab("LeftPickup.skill")
    document = json.loads(path.read_text(encoding="utf-8"))
    graph = document["StateGraph"]
    first, middle, last = (s["Hash"] for s in graph["InternalStates"])
    graph["GoalStates"] = [middle]
    skill = parse_shl(document, "LeftPickup.skill")
    assert skill.goal_states == (last, middle)
    assert shl_document(skill) == document
    # goals added since import go to TrainedGoalStates; removed ones leave their list
    from dataclasses import replace

    changed = shl_document(replace(skill, goal_states=(first, middle)))["StateGraph"]
    assert changed["GoalStates"] == [middle]
    assert changed["TrainedGoalStates"] == [first]


def test_parse_does_not_change_or_keep_the_document() -> None:
    path = lab("GripperTest.skill")
    document = json.loads(path.read_text(encoding="utf-8"))
    before = copy.deepcopy(document)
    skill = parse_shl(document, "GripperTest.skill")
    assert document == before
    document["TrainingData"]["Trials"] = 99
    document["StateGraph"]["InternalStates"][0]["RewardLayers"].clear()
    assert shl_document(skill) == before


def test_training_updates_frequencies_and_incoming_states() -> None:
    path = lab("LeftPickup.skill")
    skill = import_shl(path)
    a, b, c = skill.states
    trained = reinforce(reinforce(skill, [a, b, c]), [a, c])
    states = shl_document(trained)["StateGraph"]["InternalStates"]
    assert states[0]["Transitions"] == [
        {
            "Action": "SAFESEARCH",
            "Targets": [{"Target": b, "Frequency": 2}, {"Target": c, "Frequency": 1}],
        }
    ]
    assert states[1]["Transitions"][0]["Targets"] == [{"Target": c, "Frequency": 2}]
    assert states[2]["IncomingStates"] == [b, a]
    # the lab lists edges under their source state: same edges, in state order
    back = import_shl_text(dumps_shl(trained)).transitions
    assert set(back) == set(trained.transitions)
    assert [e.source for e in back] == [a, a, b]


def import_shl_text(text: str) -> Skill:
    return parse_shl(json.loads(text), "<text>")


def test_transition_groups_survive_unusual_layouts() -> None:
    path = lab("GripperTest.skill")
    document = json.loads(path.read_text(encoding="utf-8"))
    first = document["StateGraph"]["InternalStates"][0]
    loop, goal = (t["Target"] for t in first["Transitions"][0]["Targets"])
    first["Transitions"] = [
        {"Action": "SAFESEARCH", "Targets": [{"Target": loop, "Frequency": 2}]},
        {"Action": "SAFESEARCH", "Targets": [{"Target": goal, "Frequency": 1.5}]},
        {"Action": "OTHER", "Targets": []},
        {"Action": "OTHER", "Targets": [{"Target": goal, "Frequency": 0}]},
    ]
    skill = parse_shl(document, "x.skill")
    assert [e.action for e in skill.transitions] == ["SAFESEARCH", "SAFESEARCH", "OTHER"]
    assert shl_document(skill) == document


def test_unknown_fields_are_kept() -> None:
    path = lab("GripperTest.skill")
    document = json.loads(path.read_text(encoding="utf-8"))
    document["Future"] = {"x": [1, 2]}
    document["StateGraph"]["Extra"] = 1
    document["StateGraph"]["InternalStates"][1]["Note"] = "hi"
    del document["Metadata"]
    skill = parse_shl(document, "x.skill")
    assert json.dumps(shl_document(skill)) == json.dumps(document), "values and key order"


def test_a_skill_made_here_exports_in_the_lab_shape(tmp_path: Path) -> None:
    values = [dict.fromkeys(JOINTS, 0.1 * k + 0.5) | {"left_arm_finger_l": 0.01} for k in range(3)]
    states = {f"s{k}": SkillState(f"s{k}", v) for k, v in enumerate(values)}
    skill = Skill(
        name="Made",
        features=(*JOINTS, "left_arm_finger_l"),
        states=states,
        transitions=(Transition("s0", "s1", 3.0), Transition("s1", "s2", 1.0, "OTHER")),
        initiate_states=("s0",),
        goal_states=("s2",),
        preconditions=(["at", "arm", "home"],),
    )
    document = shl_document(skill)
    assert list(document) == [
        "name",
        "TrainingData",
        "SensorList",
        "RequiredToolsList",
        "SkillTags",
        "RequiredObjectList",
        "ProhibitedObjectList",
        "Preconditions",
        "Postconditions",
        "Metadata",
        "StateGraph",
    ]
    graph = document["StateGraph"]
    assert graph["GoalStates"] == []
    assert graph["TrainedGoalStates"] == ["s2"]
    assert document["SensorList"][-1] == "GLaDOS_gripper_finger_joint_l"
    assert graph["InternalStates"][1]["IncomingStates"] == ["s0"]
    assert graph["InternalStates"][1]["Transitions"] == [
        {"Action": "OTHER", "Targets": [{"Target": "s2", "Frequency": 1}]}
    ]
    back = import_shl(export_shl(skill, tmp_path / "Made.skill"))
    assert back.features == skill.features
    assert back.transitions == skill.transitions
    assert back.goal_states == skill.goal_states
    assert back.preconditions == skill.preconditions
    assert [s.values for s in back.states.values()] == [s.values for s in states.values()]
    assert all(s.end_effector is not None for s in back.states.values())


def test_export_refuses_what_the_lab_cannot_hold() -> None:
    relative = Skill("Rel", ("tcp_from_blue_block_x",), {}, reference="blue_block")
    with pytest.raises(SkillError, match="reference object"):
        shl_document(relative)
    with pytest.raises(SkillError, match="skill 'Rel': feature 'tcp_from_blue_block_x'"):
        shl_document(Skill("Rel", ("tcp_from_blue_block_x",), {}))


def test_sensor_names() -> None:
    assert sensor_to_feature("GLaDOS_joint_5") == "left_arm_joint_5"
    assert sensor_to_feature("GLaDOS_gripper_finger_joint_r") == "left_arm_finger_r"
    two = {"GLaDOS": "left_arm", "Wheatley": "right_arm"}
    assert sensor_to_feature("Wheatley_joint_1", two) == "right_arm_joint_1"
    assert feature_to_sensor("right_arm_finger_l", two) == "Wheatley_gripper_finger_joint_l"
    for bad in ("GLaDOS_joint_6", "GLaDOS_joint_0", "GLaDOS_gripper", "Other_joint_1", "joint_1"):
        with pytest.raises(SkillError, match=f"unknown sensor '{bad}'"):
            sensor_to_feature(bad)


@pytest.mark.parametrize(
    ("prefix_map", "message"),
    [
        ({}, "non-empty mapping"),
        ({"GLaDOS": ""}, "non-empty strings"),
        ({"": "left_arm"}, "non-empty strings"),
        ({"A": "left_arm", "B": "left_arm"}, "'A' and 'B' both map to arm 'left_arm'"),
    ],
)
def test_bad_prefix_maps(prefix_map: dict[str, str], message: str) -> None:
    with pytest.raises(SkillError, match=message):
        check_prefix_map(prefix_map)


# --- broken files ----------------------------------------------------------------------------

Document = dict[str, Any]


def _state(doc: Document, k: int) -> Document:
    state: Document = doc["StateGraph"]["InternalStates"][k]
    return state


def _target(doc: Document) -> Document:
    target: Document = _state(doc, 0)["Transitions"][0]["Targets"][0]
    return target


def _set(getter: Callable[[Document], Any], key: str, value: Any) -> Callable[[Document], None]:
    def change(doc: Document) -> None:
        getter(doc)[key] = value

    return change


def _drop(getter: Callable[[Document], Any], key: str) -> Callable[[Document], None]:
    def change(doc: Document) -> None:
        del getter(doc)[key]

    return change


def _top(doc: Document) -> Document:
    return doc


def _graph(doc: Document) -> Document:
    graph: Document = doc["StateGraph"]
    return graph


def _robot(doc: Document) -> Document:
    robot: Document = _state(doc, 2)["RobotVector"]
    return robot


def _group(doc: Document) -> Document:
    group: Document = _state(doc, 0)["Transitions"][0]
    return group


def _duplicate_hash(doc: Document) -> None:
    _state(doc, 1)["Hash"] = _state(doc, 0)["Hash"]


S2 = "StateGraph.InternalStates[2]"
T0 = "StateGraph.InternalStates[0].Transitions[0]"

BROKEN: list[tuple[str, Callable[[Document], None], str]] = [
    ("no-name", _drop(_top, "name"), "name: missing"),
    ("name-number", _set(_top, "name", 3), "name: expected a string, got a number"),
    ("no-sensors", _drop(_top, "SensorList"), "SensorList: missing"),
    ("sensors-object", _set(_top, "SensorList", {}), "SensorList: expected an array"),
    (
        "unknown-sensor",
        lambda d: d["SensorList"].__setitem__(2, "Wheatley_joint_1"),
        "SensorList[2]: unknown sensor 'Wheatley_joint_1'",
    ),
    (
        "sixth-joint",
        lambda d: d["SensorList"].__setitem__(6, "GLaDOS_joint_6"),
        "SensorList[6]: unknown sensor 'GLaDOS_joint_6'",
    ),
    (
        "sensor-twice",
        lambda d: d["SensorList"].__setitem__(1, "GLaDOS_gripper_finger_joint_l"),
        "SensorList[1]: sensor 'GLaDOS_gripper_finger_joint_l' is listed twice",
    ),
    ("preconditions-object", _set(_top, "Preconditions", {}), "Preconditions: expected an array"),
    ("no-graph", _drop(_top, "StateGraph"), "StateGraph: missing"),
    ("graph-array", _set(_top, "StateGraph", []), "StateGraph: expected an object"),
    ("no-states", _drop(_graph, "InternalStates"), "StateGraph.InternalStates: missing"),
    ("no-initiate", _drop(_graph, "InitiateStates"), "StateGraph.InitiateStates: missing"),
    (
        "initiate-string",
        _set(_graph, "InitiateStates", "abc"),
        "StateGraph.InitiateStates: expected an array, got a string",
    ),
    (
        "dangling-initiate",
        _set(_graph, "InitiateStates", ["abc"]),
        "StateGraph.InitiateStates[0]: unknown state 'abc'",
    ),
    (
        "dangling-goal",
        _set(_graph, "GoalStates", ["abc"]),
        "StateGraph.GoalStates[0]: unknown state 'abc'",
    ),
    (
        "dangling-trained-goal",
        lambda d: d["StateGraph"]["TrainedGoalStates"].append("abc"),
        "StateGraph.TrainedGoalStates[1]: unknown state 'abc'",
    ),
    (
        "goal-number",
        _set(_graph, "TrainedGoalStates", [7]),
        "StateGraph.TrainedGoalStates[0]: expected a string, got a number",
    ),
    (
        "state-array",
        lambda d: d["StateGraph"]["InternalStates"].__setitem__(1, []),
        "StateGraph.InternalStates[1]: expected an object, got an array",
    ),
    ("no-hash", _drop(lambda d: _state(d, 2), "Hash"), f"{S2}.Hash: missing"),
    ("empty-hash", _set(lambda d: _state(d, 2), "Hash", ""), f"{S2}.Hash: expected a non-empty"),
    (
        "duplicate-hash",
        _duplicate_hash,
        "StateGraph.InternalStates[1].Hash: duplicate state 'b9b951ee098267fb285a9d3809100a42' "
        "(also StateGraph.InternalStates[0].Hash)",
    ),
    ("no-robot-vector", _drop(lambda d: _state(d, 2), "RobotVector"), f"{S2}.RobotVector: missing"),
    (
        "robot-vector-array",
        _set(lambda d: _state(d, 2), "RobotVector", [1.0]),
        f"{S2}.RobotVector: expected an object, got an array",
    ),
    (
        "value-string",
        _set(_robot, "GLaDOS_joint_3", "1.2"),
        f"{S2}.RobotVector.GLaDOS_joint_3: expected a number, got a string '1.2'",
    ),
    (
        "value-null",
        _set(_robot, "GLaDOS_joint_3", None),
        f"{S2}.RobotVector.GLaDOS_joint_3: expected a number, got null",
    ),
    (
        "value-bool",
        _set(_robot, "GLaDOS_joint_3", True),
        f"{S2}.RobotVector.GLaDOS_joint_3: expected a number, got a boolean",
    ),
    (
        "value-nan",
        _set(_robot, "GLaDOS_joint_3", float("nan")),
        f"{S2}.RobotVector.GLaDOS_joint_3: expected a finite number, got nan",
    ),
    (
        "value-unlisted-sensor",
        _set(_robot, "GLaDOS_joint_9", 0.0),
        f"{S2}.RobotVector.GLaDOS_joint_9: sensor 'GLaDOS_joint_9' is not in SensorList",
    ),
    ("no-transitions", _drop(lambda d: _state(d, 2), "Transitions"), f"{S2}.Transitions: missing"),
    ("no-action", _drop(_group, "Action"), f"{T0}.Action: missing"),
    ("no-targets", _drop(_group, "Targets"), f"{T0}.Targets: missing"),
    ("group-extra", _set(_group, "Weight", 1), f"{T0}.Weight: unknown field"),
    ("no-target", _drop(_target, "Target"), f"{T0}.Targets[0].Target: missing"),
    (
        "dangling-target",
        _set(_target, "Target", "abc"),
        f"{T0}.Targets[0].Target: unknown state 'abc'",
    ),
    ("no-frequency", _drop(_target, "Frequency"), f"{T0}.Targets[0].Frequency: missing"),
    (
        "negative-frequency",
        _set(_target, "Frequency", -1),
        f"{T0}.Targets[0].Frequency: expected a number >= 0, got -1",
    ),
    (
        "frequency-string",
        _set(_target, "Frequency", "1"),
        f"{T0}.Targets[0].Frequency: expected a number, got a string",
    ),
    ("target-extra", _set(_target, "Reward", 1), f"{T0}.Targets[0].Reward: unknown field"),
    (
        "dangling-incoming",
        _set(lambda d: _state(d, 2), "IncomingStates", ["abc"]),
        f"{S2}.IncomingStates[0]: unknown state 'abc'",
    ),
]


@pytest.mark.parametrize(("change", "message"), [pytest.param(c, m, id=i) for i, c, m in BROKEN])
def test_a_broken_file_names_the_file_and_the_field(
    change: Callable[[Document], None], message: str, tmp_path: Path
) -> None:
    original = lab("LeftPickup.skill")
    document = json.loads(original.read_text(encoding="utf-8"))
    change(document)
    path = tmp_path / "LeftPickup.skill"
    path.write_text(json.dumps(document, indent=4), encoding="utf-8")
    with pytest.raises(SkillError) as caught:
        import_shl(path)
    assert str(caught.value).startswith(f"{path}: "), str(caught.value)
    assert message in str(caught.value)


def test_the_documented_example_message(tmp_path: Path) -> None:
    original = lab("LeftPickup.skill")
    document = json.loads(original.read_text(encoding="utf-8"))
    _state(document, 2)["Transitions"] = [
        {"Action": "SAFESEARCH", "Targets": [{"Target": "abc", "Frequency": 1}]}
    ]
    with pytest.raises(ValueError, match="unknown state") as caught:
        parse_shl(document, "LeftPickup.skill")
    assert str(caught.value) == (
        "LeftPickup.skill: StateGraph.InternalStates[2].Transitions[0].Targets[0].Target: "
        "unknown state 'abc'"
    )


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"{", "not valid JSON"),
        (b"", "not valid JSON"),
        (b"[1, 2]", "the document: expected an object, got an array"),
        (b'"text"', "the document: expected an object, got a string"),
        (b'{"name": "a", "name": "b"}', "key 'name' appears twice"),
        (b"\xff\xfe{}", "not UTF-8"),
    ],
)
def test_files_that_are_not_lab_documents(content: bytes, message: str, tmp_path: Path) -> None:
    path = tmp_path / "Bad.skill"
    path.write_bytes(content)
    with pytest.raises(SkillError, match=message) as caught:
        import_shl(path)
    assert str(caught.value).startswith(f"{path}: ")


def test_a_missing_file_is_not_found(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        import_shl(tmp_path / "None.skill")


def test_a_failed_import_leaves_nothing_behind(tmp_path: Path) -> None:
    original = lab("LeftPickup.skill")
    good = import_shl(original)
    broken = tmp_path / "LeftPickup.skill"
    broken.write_text(original.read_text(encoding="utf-8").replace('"Frequency": 1', '"x": 1'))
    with pytest.raises(SkillError):
        import_shl(broken)
    assert import_shl(original) == good


def test_inconsistent_incoming_states_are_recomputed() -> None:
    document = json.loads(lab("LeftPickup.skill").read_text(encoding="utf-8"))
    states = document["StateGraph"]["InternalStates"]
    states[2]["IncomingStates"] = [states[0]["Hash"]]
    exported = shl_document(parse_shl(document, "x.skill"))
    assert exported["StateGraph"]["InternalStates"][2]["IncomingStates"] == [states[1]["Hash"]]


LAB_FEATURES = [*JOINTS, "left_arm_finger_l", "left_arm_finger_r"]


@st.composite
def lab_skills(draw: st.DrawFn) -> Skill:
    """Skills made here over the lab's features, edges recorded in state order."""
    order = draw(st.permutations(LAB_FEATURES))
    features = order[: draw(st.integers(1, len(order)))]
    ids = draw(
        st.lists(
            st.text("0123456789abcdef", min_size=1, max_size=8), min_size=1, max_size=6, unique=True
        )
    )
    finite = st.floats(-6.0, 6.0, allow_nan=False)
    states = {
        sid: SkillState(sid, {f: draw(finite) for f in features if draw(st.booleans())})
        for sid in ids
    }
    edges = [
        Transition(
            a,
            draw(st.sampled_from(ids)),
            draw(st.floats(0, 50)),
            draw(st.sampled_from(["SAFESEARCH", "OTHER"])),
        )
        for a in ids
        for _ in range(draw(st.integers(0, 3)))
    ]
    return Skill(
        name="Random",
        features=tuple(features),
        states=states,
        transitions=tuple(edges),
        initiate_states=tuple(draw(st.lists(st.sampled_from(ids), max_size=2))),
        goal_states=tuple(draw(st.lists(st.sampled_from(ids), max_size=2, unique=True))),
    )


@settings(max_examples=100, deadline=None)
@given(lab_skills())
def test_skills_made_here_survive_the_lab_format(skill: Skill) -> None:
    text = dumps_shl(skill)
    back = parse_shl(json.loads(text), "<random>")
    assert back.features == skill.features
    assert [s.values for s in back.states.values()] == [s.values for s in skill.states.values()]
    assert back.transitions == skill.transitions
    assert back.initiate_states == skill.initiate_states
    assert back.goal_states == skill.goal_states
    assert dumps_shl(back) == text
