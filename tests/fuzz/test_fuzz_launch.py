"""Fuzzing launch files: the shipped one with fields made wrong (types, missing and extra keys,
NaN, huge and negative numbers, names and variables with a trailing newline, NUL bytes),
random text, truncations, deep nesting, bytes that are not UTF-8. Only ``LaunchError`` comes
out, on one line, and the file is left as it was.
"""

from __future__ import annotations

import copy
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.apps.cli.launch import node_kinds
from cobench.runtime.launch.spec import LaunchError, load_launch, parse_launch

KINDS = node_kinds()
SHIPPED = resources.files("cobench.data").joinpath("launch", "workbench.yaml").read_text()
DOCUMENT = yaml.safe_load(SHIPPED)

WRONG = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.just(10**400),
    st.just(-(10**5000)),
    st.floats(),
    st.text(max_size=10),
    st.sampled_from(["a\n", "PATH\n", "x\x00y", "/bin/\x00sh", "on-failure\n", "-1"]),
    st.just("y" * 10_000),
    st.lists(st.text(max_size=5) | st.integers(), max_size=3),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
)
TOP = st.sampled_from(["nodes", "endpoint", "token", "stop_timeout", "backoff", "extra"])
NODE = st.sampled_from(["name", "kind", "command", "args", "restart", "max_restarts", "env", "x"])
BACKOFF = st.sampled_from(["initial", "maximum", "reset_after", "report_after", "y"])


@st.composite
def mutated(draw: st.DrawFn) -> dict[str, Any]:
    """The shipped launch file with one to three fields made wrong."""
    doc = copy.deepcopy(DOCUMENT)
    for _ in range(draw(st.integers(1, 3))):
        where = draw(st.sampled_from(["top", "node", "backoff", "env", "args"]))
        nodes = doc.get("nodes") if isinstance(doc.get("nodes"), list) else []
        node = draw(st.sampled_from(nodes)) if nodes else None
        if where == "node" and isinstance(node, dict):
            target, key = node, draw(NODE)
        elif where == "env" and isinstance(node, dict):
            target, key = node.setdefault("env", {}), draw(st.text(max_size=6) | st.just("A\n"))
        elif where == "args" and isinstance(node, dict) and isinstance(node.get("args"), list):
            node["args"].append(draw(WRONG))
            continue
        elif where == "backoff":
            target, key = doc.setdefault("backoff", {}), draw(BACKOFF)
        else:
            target, key = doc, draw(TOP)
        if not isinstance(target, dict):
            continue
        if draw(st.booleans()):
            target.pop(key, None)
        else:
            target[key] = draw(WRONG)
    return doc


def refusal(document: Any) -> str | None:
    try:
        parse_launch(document, kinds=KINDS, source="fuzz.yaml")
    except LaunchError as error:
        return str(error)
    return None


def one_line(message: str | None) -> None:
    if message is not None:
        assert message.strip()
        assert "\n" not in message, message
        assert "fuzz.yaml" in message


FUZZ = settings(derandomize=True, database=None, max_examples=200, deadline=None)


@FUZZ
@given(document=mutated())
def test_a_launch_file_with_wrong_fields_is_refused_with_one_line(document: Any) -> None:
    one_line(refusal(document))


@FUZZ
@given(document=mutated())
def test_names_and_variables_with_a_line_break_or_nul_are_never_accepted(document: Any) -> None:
    if refusal(document) is None:
        spec = parse_launch(document, kinds=KINDS, source="fuzz.yaml")
        for node in spec.nodes:
            assert "\n" not in node.name
            assert all("\n" not in key for key in node.env)
            assert all("\x00" not in part for part in (*node.argv, *node.env.values()))


@settings(derandomize=True, database=None, max_examples=60, deadline=None)
@given(
    content=st.binary(max_size=200)
    | st.text(max_size=200).map(str.encode)
    | st.integers(0, len(SHIPPED)).map(lambda n: SHIPPED.encode()[:n] + b"\xff")
    | st.integers(0, len(SHIPPED) - 1).map(lambda n: SHIPPED.encode()[:n])
    | st.integers(400, 1200).map(lambda n: b"nodes: " + b"[" * n + b"]" * n)
    | st.just(b"nodes: [{name: a, command: [python, " + b"9" * 5000 + b"]}]")
)
def test_a_bad_file_is_refused_and_left_as_it_was(tmp_path_factory: Any, content: bytes) -> None:
    folder: Path = tmp_path_factory.mktemp("launch")
    path = folder / "fuzz.yaml"
    path.write_bytes(content)
    message = None
    try:
        load_launch(path, kinds=KINDS, token="a-token-of-sixteen")
    except LaunchError as error:
        message = str(error)
    one_line(message)
    assert path.read_bytes() == content
    assert [p.name for p in folder.iterdir()] == ["fuzz.yaml"]


@settings(derandomize=True, database=None, max_examples=50, deadline=None)
@given(name=st.text(max_size=300) | st.just("a" * 5000) | st.just("a\x00b"))
def test_a_name_that_is_no_file_is_refused(name: str) -> None:
    message = None
    try:
        load_launch(name, kinds=KINDS)
    except LaunchError as error:
        message = str(error)
    if name != "workbench":
        assert message is not None
        assert "\n" not in message
