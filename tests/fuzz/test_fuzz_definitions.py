"""Fuzzing task definitions: structurally plausible but wrong documents (wrong types, missing
and extra keys, NaN, huge values, deep nesting, YAML alias bombs), random text and bytes, and
truncations of a shipped file. Only ``TaskDefinitionError`` comes out, on one line, and the
file read is left as it was.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.tasks import TaskDefinitionError, load_definition, load_task_definition, parse_text
from cobench.tasks.parsing import MAX_DEPTH, MAX_NODES

VALID = load_task_definition("construction").to_dict()
VALID_YAML = yaml.safe_dump(VALID, sort_keys=False)

HUGE = "HUGE_INT"
"""Stands for an int of 5000 digits, written into the text (no writer writes one)."""

WRONG = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.just(HUGE),
    st.floats(),
    st.text(max_size=10),
    st.just("x" * 100_000),
    st.lists(st.integers(), max_size=3),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
)
KEYS = st.sampled_from(["id", "name", "kind", "skill", "preconditions", "children", "extra"])


def nodes(document: dict[str, Any]) -> list[dict[str, Any]]:
    """The nodes of a (maybe already mutated) document that are still mappings."""
    found, pending = [], [document.get("root")]
    while pending:
        node = pending.pop()
        if isinstance(node, dict):
            found.append(node)
            children = node.get("children")
            pending.extend(children if isinstance(children, list) else [])
    return found


@st.composite
def mutated(draw: st.DrawFn) -> dict[str, Any]:
    """The construction task with one to three of its fields made wrong."""
    document = copy.deepcopy(VALID)
    for _ in range(draw(st.integers(1, 3))):
        where = draw(st.sampled_from(["top", "node"]))
        if where == "top" or not nodes(document):
            target = document
            key = draw(st.sampled_from(["name", "description", "root", "extra"]))
        else:
            target = draw(st.sampled_from(nodes(document)))
            key = draw(KEYS)
        if draw(st.booleans()):
            target.pop(key, None)
        else:
            target[key] = draw(WRONG)
    return document


def refusal(text: str, fmt: str) -> str | None:
    """The ``TaskDefinitionError`` of ``parse_text``, None if the text is a valid task; any
    other exception fails the test."""
    try:
        parse_text(text, fmt)  # type: ignore[arg-type]
    except TaskDefinitionError as error:
        return str(error)
    return None


def assert_refused(text: str, fmt: str) -> None:
    """``parse_text`` builds a definition or raises ``TaskDefinitionError`` on one line."""
    message = refusal(text, fmt)
    if message is not None:
        assert message.strip()
        assert "\n" not in message, message


FUZZ = settings(derandomize=True, database=None, max_examples=200, deadline=None)


@FUZZ
@given(document=mutated(), fmt=st.sampled_from(["json", "yaml"]))
def test_a_document_with_wrong_fields_is_refused_with_one_line(
    document: dict[str, Any], fmt: str
) -> None:
    text = json.dumps(document) if fmt == "json" else yaml.safe_dump(document)
    text = text.replace(f'"{HUGE}"', HUGE).replace(HUGE, "9" * 5000)
    assert_refused(text, fmt)


@FUZZ
@given(text=st.text(max_size=300), fmt=st.sampled_from(["json", "yaml"]))
def test_random_text_is_refused_with_one_line(text: str, fmt: str) -> None:
    assert_refused(text, fmt)


@FUZZ
@given(cut=st.integers(0, len(VALID_YAML) - 1), fmt=st.sampled_from(["json", "yaml"]))
def test_a_truncated_file_is_refused_with_one_line(cut: int, fmt: str) -> None:
    text = VALID_YAML if fmt == "yaml" else json.dumps(VALID, indent=1)
    assert_refused(text[:cut], fmt)


@settings(derandomize=True, database=None, max_examples=10, deadline=None)
@given(
    depth=st.integers(MAX_DEPTH + 1, 299) | st.integers(3000, 8000),
    fmt=st.sampled_from(["json", "yaml"]),
)
def test_nesting_too_deep_is_refused(depth: int, fmt: str) -> None:
    if depth < 300:  # a tree of nodes that deep
        node: dict[str, Any] = {"id": "leaf", "kind": "skill", "skill": "s"}
        for k in range(depth):
            node = {"id": f"n{k}", "kind": "sequence", "children": [node]}
        text = json.dumps({"name": "deep", "root": node})
    else:  # any value that deep: deeper than the parser's own recursion goes
        text = "[" * depth + "]" * depth
    message = refusal(text, fmt)
    assert message is not None, "a task nested that deep was accepted"
    assert "\n" not in message
    assert "deep" in message


def test_a_yaml_alias_bomb_is_refused_quickly() -> None:
    node = "&n0 {id: x, kind: skill, skill: s}"
    for k in range(1, 25):  # 2**24 nodes, in 25 lines
        node = f"&n{k} {{id: y{k}, kind: parallel, children: [{node}, *n{k - 1}]}}"
    with pytest.raises(TaskDefinitionError, match=f"more than {MAX_NODES} nodes"):
        parse_text(f"name: bomb\nroot: {node}", "yaml")


@settings(derandomize=True, database=None, max_examples=100, deadline=None)
@given(
    content=st.binary(max_size=300)
    | st.integers(0, len(VALID_YAML)).map(lambda n: VALID_YAML.encode()[:n] + b"\xff\xfe"),
    suffix=st.sampled_from([".yaml", ".json", ".yml"]),
)
def test_a_bad_file_is_refused_and_left_as_it_was(
    tmp_path_factory: Any, content: bytes, suffix: str
) -> None:
    folder: Path = tmp_path_factory.mktemp("defs")
    path = folder / f"task{suffix}"
    path.write_bytes(content)
    message: str | None = None
    try:
        load_definition(path)
    except TaskDefinitionError as error:
        message = str(error)
    if message is not None:
        assert str(path) in message
        assert "\n" not in message
    assert path.read_bytes() == content
    assert [p.name for p in folder.iterdir()] == [path.name]
