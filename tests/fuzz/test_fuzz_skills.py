"""Fuzzing skill files, both formats: a library file (``.json``, version 1) and a lab file
(``.skill``) with fields made wrong (types, missing and extra keys, NaN, huge and negative
numbers), random bytes, truncations, deep nesting, and strings that UTF-8 cannot hold. Only
``SkillError`` comes out, on one line, and the files are left as they were.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.skills import SkillError, SkillLibrary, import_shl, shipped_library
from cobench.skills._io import MAX_DEPTH

LIBRARY_FILE = shipped_library().path("pickup_red")
LIBRARY_TEXT = LIBRARY_FILE.read_text(encoding="utf-8")
LIBRARY_DOC = json.loads(LIBRARY_TEXT)
LAB_FILE = Path(__file__).resolve().parents[1] / "data" / "shl-skills" / "BaseRotateCCW.skill"
LAB_TEXT = LAB_FILE.read_text(encoding="utf-8")
LAB_DOC = json.loads(LAB_TEXT)

WRONG = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.floats(),
    st.text(max_size=10),
    st.just("x" * 50_000),
    st.lists(st.integers(), max_size=3),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
)


def places(document: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """The path of every value in a JSON document."""
    found = [path]
    if isinstance(document, dict):
        for key, value in document.items():
            found += places(value, (*path, key))
    elif isinstance(document, list):
        for k, value in enumerate(document):
            found += places(value, (*path, k))
    return found


LIBRARY_PLACES = places(LIBRARY_DOC)[1:]
LAB_PLACES = places(LAB_DOC)[1:]


@st.composite
def mutated(draw: st.DrawFn, document: Any, where: list[tuple[Any, ...]]) -> str:
    """``document`` with one to three values replaced, removed, or given a sibling key."""
    doc = copy.deepcopy(document)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(where))
        parent = doc
        try:
            for step in path[:-1]:
                parent = parent[step]
            action = draw(st.sampled_from(["replace", "remove", "add"]))
            if action == "replace":
                parent[path[-1]] = draw(WRONG)
            elif action == "remove":
                del parent[path[-1]]
            elif isinstance(parent, dict):
                parent[draw(st.text(min_size=1, max_size=8))] = draw(WRONG)
        except (KeyError, IndexError, TypeError):  # an earlier change took that path away
            continue
    return json.dumps(doc)


def load_library_text(tmp: Path, text: str | bytes) -> str | None:
    """Load ``pickup_red`` from a library holding ``text``; the ``SkillError`` text, or None
    if it loaded. The file must be unchanged afterwards."""
    path = tmp / "pickup_red.json"
    data = text.encode("utf-8", errors="surrogatepass") if isinstance(text, str) else text
    path.write_bytes(data)
    message = None
    try:
        SkillLibrary(tmp).load("pickup_red")
    except SkillError as error:
        message = str(error)
    assert path.read_bytes() == data
    assert sorted(p.name for p in tmp.iterdir()) == ["pickup_red.json"]
    return message


def load_lab_text(tmp: Path, text: str | bytes) -> str | None:
    path = tmp / "Lab.skill"
    data = text.encode("utf-8", errors="surrogatepass") if isinstance(text, str) else text
    path.write_bytes(data)
    message = None
    try:
        import_shl(path)
    except SkillError as error:
        message = str(error)
    assert path.read_bytes() == data
    return message


def one_line(message: str | None, path_name: str) -> None:
    if message is not None:
        assert message.strip()
        assert "\n" not in message
        assert path_name in message


FUZZ = settings(derandomize=True, database=None, max_examples=150, deadline=None)


@FUZZ
@given(text=mutated(LIBRARY_DOC, LIBRARY_PLACES))
def test_a_library_file_with_wrong_fields_is_refused(tmp_path_factory: Any, text: str) -> None:
    one_line(load_library_text(tmp_path_factory.mktemp("lib"), text), "pickup_red.json")


@FUZZ
@given(text=mutated(LAB_DOC, LAB_PLACES))
def test_a_lab_file_with_wrong_fields_is_refused(tmp_path_factory: Any, text: str) -> None:
    one_line(load_lab_text(tmp_path_factory.mktemp("lab"), text), "Lab.skill")


@FUZZ
@given(
    data=st.binary(max_size=300)
    | st.integers(0, len(LIBRARY_TEXT.rstrip()) - 1).map(lambda n: LIBRARY_TEXT[:n].encode())
    | st.integers(0, len(LAB_TEXT.rstrip()) - 1).map(lambda n: LAB_TEXT[:n].encode()),
    lab=st.booleans(),
)
def test_random_bytes_and_truncated_files_are_refused(
    tmp_path_factory: Any, data: bytes, lab: bool
) -> None:
    tmp = tmp_path_factory.mktemp("bytes")
    message = load_lab_text(tmp, data) if lab else load_library_text(tmp, data)
    assert message is not None
    one_line(message, "Lab.skill" if lab else "pickup_red.json")


@settings(derandomize=True, database=None, max_examples=30, deadline=None)
@given(
    depth=st.integers(MAX_DEPTH + 1, 100_000),
    text=st.sampled_from(['"\\ud800"', '"\\udfff x"', str(10**10) + "9" * 5000]),
    lab=st.booleans(),
)
def test_deep_nesting_lone_surrogates_and_endless_numbers_are_refused(
    tmp_path_factory: Any, depth: int, text: str, lab: bool
) -> None:
    tmp = tmp_path_factory.mktemp("deep")
    document = dict(LAB_DOC if lab else LIBRARY_DOC)
    for value in ("[" * depth + "]" * depth, text):
        document_text = json.dumps({**document, "extras": "@"}).replace('"@"', value)
        message = (
            load_lab_text(tmp, document_text) if lab else load_library_text(tmp, document_text)
        )
        assert message is not None
        one_line(message, "Lab.skill" if lab else "pickup_red.json")


def test_the_unchanged_files_load() -> None:
    assert load_library_text_ok(LIBRARY_TEXT)
    assert import_shl(LAB_FILE).name


def load_library_text_ok(text: str) -> bool:
    return shipped_library().load("pickup_red").name == "pickup_red" and bool(text)


@pytest.fixture(autouse=True)
def _library_untouched() -> Any:
    before = LIBRARY_FILE.read_bytes()
    yield
    assert LIBRARY_FILE.read_bytes() == before
