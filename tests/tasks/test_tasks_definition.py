"""Parsing and validation of task definitions: every rule, with messages naming the node."""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path
from typing import Any

import pytest
import yaml

from cobench.tasks import (
    Kind,
    NodeSpec,
    TaskDefinition,
    TaskDefinitionError,
    TaskTree,
    load_definition,
    load_task,
    load_task_definition,
    parse_definition,
    parse_text,
    shipped_tasks,
)

CONSTRUCTION_IDS = {
    "build",
    "join_bases",
    "locate_blue",
    "push_blue",
    "rest_join",
    "place_top",
    "pickup_red",
    "place_red",
    "rest_place",
}


def small() -> dict[str, Any]:
    """A valid two-role definition that tests mutate into invalid ones."""
    return {
        "name": "small",
        "root": {
            "id": "root",
            "kind": "parallel",
            "children": [
                {
                    "id": "left",
                    "kind": "sequence",
                    "children": [
                        {"id": "l1", "kind": "skill", "skill": "s1"},
                        {"id": "l2", "kind": "skill", "skill": "s2"},
                    ],
                },
                {
                    "id": "right",
                    "kind": "sequence",
                    "children": [
                        {"id": "r1", "kind": "skill", "skill": "s3"},
                        {"id": "r2", "kind": "skill", "skill": "s4"},
                    ],
                },
            ],
        },
    }


def node(doc: dict[str, Any], *path: int) -> dict[str, Any]:
    """The node at child indices ``path`` below the root of ``doc``."""
    current: dict[str, Any] = doc["root"]
    for index in path:
        current = current["children"][index]
    return current


def rejects(doc: object, *fragments: str) -> TaskDefinitionError:
    with pytest.raises(TaskDefinitionError) as info:
        parse_definition(doc)
    for fragment in fragments:
        assert fragment in str(info.value), f"{fragment!r} not in {str(info.value)!r}"
    return info.value


# -- the shipped construction task -----------------------------------------------------------


def test_construction_has_exactly_the_papers_nodes() -> None:
    tree = load_task("construction")
    definition = tree.definition
    assert set(definition.ids) == CONSTRUCTION_IDS
    assert len(definition.ids) == len(CONSTRUCTION_IDS)
    assert definition.root.id == "build"
    assert definition.root.kind is Kind.PARALLEL
    assert definition.roles == ("join_bases", "place_top")
    join = definition.node("join_bases")
    assert join.kind is Kind.SEQUENCE
    assert [c.id for c in join.children] == ["locate_blue", "push_blue", "rest_join"]
    top = definition.node("place_top")
    assert top.kind is Kind.SEQUENCE
    assert [c.id for c in top.children] == ["pickup_red", "place_red", "rest_place"]
    assert definition.node("place_red").preconditions == ("push_blue",)
    skills = {
        i: definition.node(i).skill for i in definition.ids if not definition.node(i).is_composite
    }
    assert skills == {
        "locate_blue": "locate_blue",
        "push_blue": "push_blue",
        "rest_join": "rest",
        "pickup_red": "pickup_red",
        "place_red": "place_red",
        "rest_place": "rest",
    }
    assert definition.node("locate_blue").name == "Locate Blue Block"
    assert tree.name == "construction"


def test_construction_effective_preconditions_include_sequence_order() -> None:
    definition = load_task_definition("construction")
    assert definition.preconditions("locate_blue") == ()
    assert definition.preconditions("pickup_red") == ()
    assert definition.preconditions("push_blue") == ("locate_blue",)
    assert definition.preconditions("rest_join") == ("push_blue",)
    assert definition.preconditions("place_red") == ("pickup_red", "push_blue")
    assert definition.preconditions("rest_place") == ("place_red",)


def test_shipped_tasks_lists_construction() -> None:
    assert "construction" in shipped_tasks()


def test_unknown_shipped_name_says_what_exists() -> None:
    with pytest.raises(TaskDefinitionError, match="no shipped task named 'nope'") as info:
        load_task("nope")
    assert "construction" in str(info.value)


def test_load_task_by_path(tmp_path: Path) -> None:
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(small()))
    assert load_task(path).definition.ids[0] == "root"
    assert load_task(str(path)).name == "small"


def test_missing_file_is_file_not_found(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        load_task(tmp_path / "absent.yaml")


# -- formats ---------------------------------------------------------------------------------


def test_json_and_yaml_give_the_same_definition(tmp_path: Path) -> None:
    as_json = tmp_path / "small.json"
    as_yaml = tmp_path / "small.yml"
    as_json.write_text(json.dumps(small()))
    as_yaml.write_text(yaml.safe_dump(small()))
    from_json = TaskTree.from_file(as_json)
    from_yaml = TaskTree.from_file(as_yaml)
    assert from_json.definition == from_yaml.definition
    assert from_json.snapshot() == from_yaml.snapshot()
    assert from_json.definition.source == str(as_json)


def test_from_dict_and_to_dict_round_trip() -> None:
    definition = load_task_definition("construction")
    again = TaskTree.from_dict(definition.to_dict()).definition
    assert again == definition
    assert json.loads(json.dumps(definition.to_dict())) == definition.to_dict()


def test_names_default_from_ids() -> None:
    definition = parse_definition(small())
    assert definition.node("l1").name == "L1"
    assert NodeSpec(id="push_blue", kind=Kind.SKILL, skill="x").name == "Push Blue"


def test_optional_keys_may_be_null() -> None:
    doc = small()
    node(doc, 0, 0).update(name=None, preconditions=None)
    doc["description"] = None
    assert parse_definition(doc).node("l1").name == "L1"


def test_error_names_the_file(tmp_path: Path) -> None:
    doc = small()
    node(doc, 0, 1)["id"] = "l1"
    for path, text in [
        (tmp_path / "bad.yaml", yaml.safe_dump(doc)),
        (tmp_path / "bad.json", json.dumps(doc)),
    ]:
        path.write_text(text)
        with pytest.raises(TaskDefinitionError) as info:
            load_definition(path)
        assert str(path) in str(info.value)
        assert "'l1'" in str(info.value)
        assert info.value.source == str(path)


def test_invalid_yaml_and_json_name_the_file(tmp_path: Path) -> None:
    bad_yaml = tmp_path / "broken.yaml"
    bad_yaml.write_text("name: [unclosed\n")
    with pytest.raises(TaskDefinitionError, match=re.escape(f"{bad_yaml}: not valid YAML")):
        load_definition(bad_yaml)
    bad_json = tmp_path / "broken.json"
    bad_json.write_text("{")
    with pytest.raises(TaskDefinitionError, match=re.escape(f"{bad_json}: not valid JSON")):
        load_definition(bad_json)


def test_unknown_suffix(tmp_path: Path) -> None:
    path = tmp_path / "task.txt"
    path.write_text("{}")
    with pytest.raises(TaskDefinitionError, match=r"unknown file type '\.txt'"):
        load_definition(path)


def test_parse_text_yaml_and_json_agree() -> None:
    text = json.dumps(small())
    assert parse_text(text, "json") == parse_text(text, "yaml")


# -- validation rules ------------------------------------------------------------------------


def test_duplicate_id() -> None:
    doc = small()
    node(doc, 1, 1)["id"] = "l2"
    err = rejects(doc, "node 'l2'", "duplicate id", "unique")
    assert err.node == "l2"


def test_precondition_on_missing_node() -> None:
    doc = small()
    node(doc, 1, 0)["preconditions"] = ["ghost"]
    err = rejects(doc, "node 'r1'", "precondition 'ghost' is not a node of this task")
    assert err.node == "r1"


def test_node_requiring_itself() -> None:
    doc = small()
    node(doc, 0, 0)["preconditions"] = ["l1"]
    rejects(doc, "node 'l1'", "requires itself")


def test_node_requiring_its_ancestor() -> None:
    doc = small()
    node(doc, 0, 1)["preconditions"] = ["left"]
    rejects(doc, "node 'l2'", "own ancestor 'left'", "deadlock")


def test_node_requiring_its_descendant() -> None:
    doc = small()
    node(doc, 0)["preconditions"] = ["l2"]
    rejects(doc, "node 'left'", "own descendant 'l2'", "deadlock")


def test_direct_cycle_between_preconditions() -> None:
    doc = small()
    node(doc, 0, 0)["preconditions"] = ["r1"]
    node(doc, 1, 0)["preconditions"] = ["l1"]
    err = rejects(doc, "precondition cycle", "'l1' -> 'r1' -> 'l1'")
    assert err.node == "l1"


def test_cycle_through_sequence_order() -> None:
    doc = small()
    node(doc, 0, 0)["preconditions"] = ["l2"]  # l2 already waits for l1 (sequence)
    rejects(doc, "node 'l1'", "precondition cycle", "'l1' -> 'l2' -> 'l1'", "previous sibling")


def test_cycle_through_inherited_preconditions() -> None:
    doc = small()
    node(doc, 0)["preconditions"] = ["r2"]  # everything under left waits for r2
    node(doc, 1, 0)["preconditions"] = ["l1"]  # r2 waits for r1, which waits for l1
    rejects(doc, "precondition cycle")


def test_duplicate_precondition() -> None:
    doc = small()
    node(doc, 1, 0)["preconditions"] = ["l1", "l1"]
    rejects(doc, "node 'r1'", "'l1' is listed twice")


def test_empty_composite() -> None:
    doc = small()
    node(doc, 1)["children"] = []
    rejects(doc, "node 'right'", "sequence node has no children", "at least one child")


def test_composite_without_children_key() -> None:
    doc = small()
    del node(doc, 1)["children"]
    rejects(doc, "node 'right'", "has no children")


def test_unknown_kind() -> None:
    doc = small()
    node(doc, 0, 0)["kind"] = "selector"
    rejects(doc, "node 'l1'", "unknown kind 'selector'", "'sequence', 'parallel', 'skill'")


def test_missing_kind() -> None:
    doc = small()
    del node(doc, 0, 0)["kind"]
    rejects(doc, "node 'l1'", "missing 'kind'")


def test_skill_without_skill_name() -> None:
    doc = small()
    del node(doc, 0, 1)["skill"]
    rejects(doc, "node 'l2'", "needs a 'skill'")


def test_composite_with_skill() -> None:
    doc = small()
    node(doc, 1)["skill"] = "rest"
    rejects(doc, "node 'right'", "sequence node names a skill ('rest')")


def test_skill_with_children() -> None:
    doc = small()
    node(doc, 0, 0)["children"] = [{"id": "x", "kind": "skill", "skill": "x"}]
    rejects(doc, "node 'l1'", "skill node has children")


def test_root_must_be_composite() -> None:
    doc = {"name": "one", "root": {"id": "only", "kind": "skill", "skill": "s"}}
    rejects(doc, "node 'only'", "root must be a 'sequence' or 'parallel'")


@pytest.mark.parametrize(
    ("key", "value", "fragment"),
    [
        ("preconditions", "l1", "'preconditions' must be a list, got str"),
        ("preconditions", [3], "precondition must be a string, got int"),
        ("children", {"id": "x"}, "'children' must be a list, got dict"),
        ("name", 5, "'name' must be a non-empty string, got 5"),
        ("name", "", "'name' must be a non-empty string"),
        ("skill", ["a"], "'skill' must be a non-empty string"),
        ("kind", 1, "unknown kind 1"),
        ("colour", "red", "unknown key(s) ['colour']"),
    ],
)
def test_bad_types_name_the_node(key: str, value: object, fragment: str) -> None:
    doc = small()
    node(doc, 1, 1)[key] = value
    err = rejects(doc, "node 'r2' (at root.children[1].children[1])", fragment)
    assert err.where == "root.children[1].children[1]"


def test_bad_id_types_and_syntax() -> None:
    doc = small()
    node(doc, 0, 0)["id"] = 7
    rejects(doc, "at root.children[0].children[0]", "id must be a string, got int 7")
    doc = small()
    node(doc, 0, 0)["id"] = "has space"
    rejects(doc, "'has space' is not a valid id")
    doc = small()
    del node(doc, 0, 0)["id"]
    rejects(doc, "at root.children[0].children[0]", "missing 'id'")


def test_node_must_be_a_mapping() -> None:
    doc = small()
    node(doc, 0)["children"][1] = "l2"
    rejects(doc, "at root.children[0].children[1]", "a node must be a mapping")


@pytest.mark.parametrize(
    ("doc", "fragment"),
    [
        ([], "must be a mapping"),
        ({"root": small()["root"]}, "missing 'name'"),
        ({"name": "x"}, "missing 'root'"),
        ({**small(), "version": 2}, "unknown key(s) ['version']"),
        ({**small(), "description": 3}, "'description' must be a string"),
        ({**small(), "name": "bad name"}, "task name 'bad name' is not a valid id"),
    ],
)
def test_bad_top_level(doc: object, fragment: str) -> None:
    rejects(copy.deepcopy(doc), fragment)


def test_programmatic_specs_are_validated_too() -> None:
    leaf = NodeSpec(id="a", kind=Kind.SKILL, skill="s")
    with pytest.raises(TaskDefinitionError, match="duplicate id"):
        TaskDefinition(name="t", root=NodeSpec(id="r", kind=Kind.PARALLEL, children=(leaf, leaf)))
    with pytest.raises(TaskDefinitionError, match="node 'a': kind must be a Kind"):
        NodeSpec(id="a", kind="skill", skill="s")  # type: ignore[arg-type]
    with pytest.raises(TaskDefinitionError, match=r"^t\.yaml: node 'r': precondition 'x'"):
        TaskDefinition(
            name="t",
            root=NodeSpec(id="r", kind=Kind.PARALLEL, children=(leaf,), preconditions=("x",)),
            source="t.yaml",
        )


def test_definition_queries() -> None:
    definition = parse_definition(small())
    assert definition.parent("l2") == "left"
    assert definition.parent("root") is None
    assert definition.ancestors("l2") == ("left", "root")
    assert definition.subtree("left") == ("left", "l1", "l2")
    assert "l1" in definition
    assert 3 not in definition
    with pytest.raises(KeyError, match="has no node 'zz'"):
        definition.node("zz")


def test_required_inherits_ancestor_preconditions() -> None:
    doc = small()
    node(doc, 1)["preconditions"] = ["l2"]
    definition = parse_definition(doc)
    assert definition.preconditions("r2") == ("r1",)
    assert definition.required("r2") == ("r1", "l2")
    assert definition.required("r1") == ("l2",)
