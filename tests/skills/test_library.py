"""The skill library: the versioned JSON format, atomic writes, names, all-or-nothing import."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest
from labdata import FILES, lab

from cobench.skills import library as library_module
from cobench.skills.library import (
    FORMAT,
    VERSION,
    SkillLibrary,
    SkillNotFoundError,
    check_skill_name,
    default_library,
    dumps_skill,
    load_skill,
    shipped_library,
    skill_from_dict,
    skill_to_dict,
)
from cobench.skills.model import Skill, SkillError, SkillState, Transition
from cobench.skills.shl import dumps_shl, import_shl


def made(name: str = "Reach", count: float = 2.0) -> Skill:
    """A skill made here, using every field of the format."""
    states = {
        "a": SkillState("a", {"left_arm_joint_1": 1.0, "tcp_from_red_block_x": -0.02}),
        "b": SkillState(
            "b",
            {"left_arm_joint_1": 1.25, "tcp_from_red_block_x": 0.0},
            (0.1, -0.2, 0.3),
            {"note": {"by": "test", "n": [1, 2]}},
        ),
    }
    return Skill(
        name=name,
        features=("left_arm_joint_1", "tcp_from_red_block_x"),
        states=states,
        transitions=(Transition("a", "b", count), Transition("b", "b", 0.5, "HOLD")),
        initiate_states=("a",),
        goal_states=("b",),
        preconditions=(["clear", "red_block"],),
        postconditions=({"holding": "red_block"},),
        reference="red_block",
        extras={"trainer": {"demonstrations": 3}},
    )


def no_temporaries(folder: Path) -> None:
    leftovers = [p.name for p in folder.iterdir() if not p.name.endswith(".json")]
    assert leftovers == []


# --- the document ----------------------------------------------------------------------------


def test_document_shape() -> None:
    document = skill_to_dict(made())
    assert list(document) == [
        "format",
        "version",
        "name",
        "features",
        "reference",
        "states",
        "transitions",
        "initiate_states",
        "goal_states",
        "preconditions",
        "postconditions",
        "extras",
    ]
    assert document["format"] == FORMAT == "cobench.skill"
    assert document["version"] == VERSION == 1
    assert document["states"][1] == {
        "id": "b",
        "values": {"left_arm_joint_1": 1.25, "tcp_from_red_block_x": 0.0},
        "end_effector": [0.1, -0.2, 0.3],
        "extras": {"note": {"by": "test", "n": [1, 2]}},
    }
    assert document["transitions"][1] == {
        "source": "b",
        "target": "b",
        "count": 0.5,
        "action": "HOLD",
    }
    assert json.loads(json.dumps(document)) == document


def test_document_round_trip() -> None:
    skill = made()
    assert skill_from_dict(json.loads(dumps_skill(skill))) == skill
    minimal = {
        "format": FORMAT,
        "version": 1,
        "name": "m",
        "features": ["f"],
        "states": [{"id": "s", "values": {"f": 1}}],
        "transitions": [{"source": "s", "target": "s"}],
    }
    loaded = skill_from_dict(minimal)
    assert loaded.transitions == (Transition("s", "s", 1.0, "SAFESEARCH"),)
    assert loaded.states["s"].end_effector is None
    assert loaded.reference is None


def good() -> dict[str, Any]:
    return skill_to_dict(made())


def _set(where: list[Any], value: Any) -> dict[str, Any]:
    document = good()
    target: Any = document
    for key in where[:-1]:
        target = target[key]
    if value is _DELETE:
        del target[where[-1]]
    else:
        target[where[-1]] = value
    return document


_DELETE = object()


@pytest.mark.parametrize(
    ("document", "message"),
    [
        ([], "the document: expected an object, got an array"),
        (_set(["format"], "shl"), "format: expected 'cobench.skill', got 'shl'"),
        (_set(["format"], _DELETE), "format: missing"),
        (_set(["version"], _DELETE), "version: missing"),
        (_set(["version"], "1"), "version: expected an integer, got a string"),
        (_set(["version"], 2), "version: version 2 is not supported (written by a newer cobench"),
        (_set(["version"], 0), "version: version 0 is not supported; this cobench reads version 1"),
        (_set(["name"], _DELETE), "name: missing"),
        (_set(["name"], ""), "name: expected a non-empty string"),
        (_set(["features"], _DELETE), "features: missing"),
        (_set(["features", 1], "left_arm_joint_1"), "features[1]: feature 'left_arm_joint_1' is"),
        (_set(["states"], _DELETE), "states: missing"),
        (_set(["colour"], "red"), "colour: unknown field"),
        (_set(["states", 1, "id"], "a"), "states[1].id: duplicate state 'a' (also states[0])"),
        (_set(["states", 1, "id"], _DELETE), "states[1].id: missing"),
        (_set(["states", 1, "speed"], 1), "states[1].speed: unknown field"),
        (
            _set(["states", 1, "values", "left_arm_joint_1"], "x"),
            "states[1].values.left_arm_joint_1: expected a number, got a string 'x'",
        ),
        (_set(["states", 1, "values", "elbow"], 1.0), "states[1].values.elbow: not one of the"),
        (_set(["states", 1, "end_effector"], [1, 2]), "states[1].end_effector: expected null or"),
        (
            _set(["states", 1, "end_effector", 2], float("inf")),
            "states[1].end_effector[2]: expected a finite number",
        ),
        (_set(["states", 1, "extras"], []), "states[1].extras: expected an object"),
        (_set(["transitions", 0, "target"], "zz"), "transitions[0].target: unknown state 'zz'"),
        (_set(["transitions", 1, "source"], _DELETE), "transitions[1].source: missing"),
        (_set(["transitions", 0, "count"], -2), "transitions[0].count: expected a number >= 0"),
        (_set(["transitions", 0, "action"], 3), "transitions[0].action: expected a string"),
        (_set(["initiate_states", 0], "zz"), "initiate_states[0]: unknown state 'zz'"),
        (_set(["goal_states"], "b"), "goal_states: expected an array, got a string"),
        (_set(["preconditions"], {}), "preconditions: expected an array"),
        (_set(["reference"], 5), "reference: expected a string"),
        (_set(["extras"], None), "extras: expected an object, got null"),
    ],
)
def test_bad_documents_name_the_source_and_field(document: Any, message: str) -> None:
    with pytest.raises(SkillError) as caught:
        skill_from_dict(document, source="Reach.json")
    assert str(caught.value).startswith("Reach.json: ")
    assert message in str(caught.value)


def test_unwritable_extras_are_refused() -> None:
    skill = Skill("k", (), {}, extras={"bad": {1, 2}})
    with pytest.raises(SkillError, match="skill 'k' cannot be written as JSON"):
        dumps_skill(skill)


@pytest.mark.parametrize("name", ["", "a b", "../x", "x/y", ".hidden", "-x", "é", "a" * 129, 3])
def test_unsafe_names_are_refused(name: Any, tmp_path: Path) -> None:
    with pytest.raises(SkillError, match="cannot be a file name"):
        check_skill_name(name)
    library = SkillLibrary(tmp_path)
    assert name not in library
    if isinstance(name, str) and name:
        with pytest.raises(SkillError, match="cannot be a file name"):
            library.save(made(name))


@pytest.mark.parametrize("name", ["a", "Pick_up-2", "_x", "9", "a" * 128])
def test_safe_names(name: str) -> None:
    assert check_skill_name(name) == name


# --- the folder ------------------------------------------------------------------------------


def test_save_load_names_delete(tmp_path: Path) -> None:
    library = SkillLibrary(tmp_path / "skills")
    assert library.names() == []
    assert "Reach" not in library
    path = library.save(made("Reach"))
    library.save(made("Carry"))
    assert path == tmp_path / "skills" / "Reach.json"
    assert json.loads(path.read_text(encoding="utf-8"))["version"] == 1
    assert library.names() == ["Carry", "Reach"]
    assert len(library) == 2
    assert "Reach" in library
    assert library.load("Reach") == made("Reach")
    library.save(made("Reach", count=7.0))
    assert library.load("Reach").transitions[0].count == 7.0
    library.delete("Carry")
    assert library.names() == ["Reach"]
    with pytest.raises(SkillNotFoundError, match="no skill 'Carry'"):
        library.delete("Carry")
    with pytest.raises(KeyError, match="no skill 'Carry' in"):
        library.load("Carry")
    no_temporaries(tmp_path / "skills")


def test_names_ignore_other_files(tmp_path: Path) -> None:
    library = SkillLibrary(tmp_path)
    library.save(made("Reach"))
    (tmp_path / "notes.txt").write_text("x")
    (tmp_path / ".Reach.json.abc.tmp").write_text("x")
    (tmp_path / "bad name.json").write_text("{}")
    (tmp_path / "folder.json").mkdir()
    assert library.names() == ["Reach"]


def test_a_lab_skill_keeps_everything_in_the_library(tmp_path: Path) -> None:
    library = SkillLibrary(tmp_path)
    for path in FILES or [lab("LeftPickup.skill")]:
        skill = import_shl(path)
        library.save(skill)
        loaded = library.load(skill.name)
        assert loaded == skill
        assert dumps_shl(loaded) == path.read_text(encoding="utf-8")


def test_the_file_must_hold_the_skill_it_is_named_for(tmp_path: Path) -> None:
    library = SkillLibrary(tmp_path)
    library.save(made("Reach"))
    os.replace(tmp_path / "Reach.json", tmp_path / "Other.json")
    with pytest.raises(SkillError, match=r"Other\.json: name: 'Reach' does not match"):
        library.load("Other")


def test_a_broken_file_is_reported_with_its_path(tmp_path: Path) -> None:
    (tmp_path / "Reach.json").write_text('{"format": "cobench.skill", "version": 9}')
    with pytest.raises(SkillError, match=r"Reach\.json: version: version 9 is not supported"):
        SkillLibrary(tmp_path).load("Reach")


def test_a_failed_write_leaves_the_old_file_and_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    library = SkillLibrary(tmp_path)
    path = library.save(made("Reach", count=1.0))
    before = path.read_bytes()

    def broken_replace(src: str, dst: str) -> None:
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk on fire"):
        library.save(made("Reach", count=5.0))
    with pytest.raises(OSError, match="disk on fire"):
        library.save(made("Fresh"))
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert library.names() == ["Reach"]
    no_temporaries(tmp_path)


def test_read_only_libraries_refuse_writes(tmp_path: Path) -> None:
    library = SkillLibrary(tmp_path, read_only=True)
    with pytest.raises(PermissionError, match="read-only"):
        library.save(made())
    with pytest.raises(PermissionError, match="read-only"):
        library.delete("Reach")
    with pytest.raises(PermissionError, match="read-only"):
        library.import_shl([])
    assert list(tmp_path.iterdir()) == []


# --- importing lab files ---------------------------------------------------------------------


def test_import_saves_every_file(tmp_path: Path) -> None:
    library = SkillLibrary(tmp_path / "lib")
    paths = FILES or [lab("LeftPickup.skill")]
    skills = library.import_shl(paths)
    assert [s.name for s in skills] == [p.stem for p in paths]
    assert library.names() == sorted(p.stem for p in paths)
    assert library.import_shl(paths[:1]) == skills[:1], "the same import again is fine"
    right = library.import_shl([lab("LeftPickup.skill")], {"GLaDOS": "right_arm"}, overwrite=True)
    assert library.load("LeftPickup") == right[0]
    assert library.load("LeftPickup").features[0] == "right_arm_finger_l"
    no_temporaries(tmp_path / "lib")


def test_import_is_all_or_nothing(tmp_path: Path) -> None:
    broken = tmp_path / "Broken.skill"
    broken.write_text(lab("HighFive.skill").read_text(encoding="utf-8").replace("Hash", "Hush"))
    library = SkillLibrary(tmp_path / "lib")
    with pytest.raises(SkillError, match=r"Broken\.skill: StateGraph\.InternalStates\[0\]\.Hash"):
        library.import_shl([lab("LeftPickup.skill"), broken, lab("StandUp.skill")])
    assert library.names() == []
    with pytest.raises(FileNotFoundError):
        library.import_shl([lab("LeftPickup.skill"), tmp_path / "none.skill"])
    assert library.names() == []


def test_import_refuses_two_files_of_one_skill(tmp_path: Path) -> None:
    copy = tmp_path / "copy.skill"
    copy.write_text(lab("StandUp.skill").read_text(encoding="utf-8"))
    library = SkillLibrary(tmp_path / "lib")
    with pytest.raises(SkillError, match=r"copy\.skill: name: skill 'StandUp' is also in"):
        library.import_shl([lab("StandUp.skill"), copy])
    assert library.names() == []


def test_import_refuses_unsafe_names(tmp_path: Path) -> None:
    document = json.loads(lab("StandUp.skill").read_text(encoding="utf-8"))
    document["name"] = "Stand up"
    path = tmp_path / "x.skill"
    path.write_text(json.dumps(document))
    with pytest.raises(SkillError, match=r"x\.skill: name: skill name 'Stand up' cannot be"):
        SkillLibrary(tmp_path / "lib").import_shl([path])


def test_import_keeps_a_different_skill_unless_told(tmp_path: Path) -> None:
    library = SkillLibrary(tmp_path)
    mine = made("StandUp")
    library.save(mine)
    with pytest.raises(SkillError, match="already has a different skill 'StandUp'"):
        library.import_shl([lab("LeftPickup.skill"), lab("StandUp.skill")])
    assert library.names() == ["StandUp"]
    assert library.load("StandUp") == mine
    library.import_shl([lab("StandUp.skill")], overwrite=True)
    assert library.load("StandUp") == import_shl(lab("StandUp.skill"))


def test_a_failed_import_write_puts_back_what_it_wrote(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    library = SkillLibrary(tmp_path)
    mine = made("LeftPickup")
    library.save(mine)
    real = library_module.write_text_atomic
    calls = []

    def flaky(path: Path, text: str) -> Path:
        calls.append(Path(path).name)
        if len(calls) == 3:
            raise OSError("disk full")
        return real(path, text)

    monkeypatch.setattr(library_module, "write_text_atomic", flaky)
    paths = [lab("LeftPickup.skill"), lab("StandUp.skill"), lab("HighFive.skill")]
    with pytest.raises(OSError, match="disk full"):
        library.import_shl(paths, overwrite=True)
    monkeypatch.undo()
    assert library.names() == ["LeftPickup"]
    assert library.load("LeftPickup") == mine
    no_temporaries(tmp_path)


# --- default and shipped libraries -----------------------------------------------------------


def test_default_library_is_in_the_data_dir(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    assert default_library().directory == tmp_path / "cobench" / "skills"


def test_shipped_skills_are_read_only_and_valid() -> None:
    shipped = shipped_library()
    assert shipped.read_only
    assert shipped.directory.parts[-2:] == ("data", "skills")
    for name in shipped.names():
        assert shipped.load(name).name == name


def test_load_skill_prefers_the_users_library(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "home"))
    fake_shipped = SkillLibrary(tmp_path / "shipped")
    fake_shipped.save(made("Both", count=1.0))
    fake_shipped.save(made("OnlyShipped"))
    monkeypatch.setattr(
        library_module,
        "shipped_library",
        lambda: SkillLibrary(fake_shipped.directory, read_only=True),
    )
    default_library().save(made("Both", count=9.0))
    assert load_skill("Both").transitions[0].count == 9.0
    assert load_skill("OnlyShipped") == made("OnlyShipped")
    other = SkillLibrary(tmp_path / "other")
    assert load_skill("Both", other).transitions[0].count == 1.0
    with pytest.raises(SkillNotFoundError, match=r"no skill 'Nope'.*among the shipped skills"):
        load_skill("Nope")
    with pytest.raises(SkillError, match="cannot be a file name"):
        load_skill("../etc")
