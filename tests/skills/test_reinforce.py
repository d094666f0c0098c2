"""Confirmed executions counted into skills: visit counts on states and transitions that leave
geometry and the played path alone, their place in the library and lab formats, and the
library's locked, atomic, versioned ``reinforce`` (and ``adopt`` of a shipped skill)."""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest
from labdata import FILES, lab

from cobench.skills import library as library_module
from cobench.skills.library import (
    SkillLibrary,
    SkillNotFoundError,
    UnknownSkillError,
    shipped_library,
    skill_from_dict,
    skill_to_dict,
)
from cobench.skills.model import Skill, SkillError, SkillState, Transition, reinforce
from cobench.skills.shl import dumps_shl, import_shl
from cobench.skills.visits import count_execution

LAB_FILES = FILES or [lab("LeftPickup.skill")]


def branching() -> Skill:
    """a -> b -> g (the played path, count 2) and a -> c -> g (count 1), plus a spare x."""
    states = {
        sid: SkillState(sid, {"left_arm_joint_1": float(k)}, (0.1 * k, 0.0, 0.2))
        for k, sid in enumerate(["a", "b", "c", "g", "x"])
    }
    edges = (
        Transition("a", "b", 2.0),
        Transition("a", "c", 1.0),
        Transition("b", "g", 1.0),
        Transition("c", "g", 1.0),
    )
    return Skill("Branch", ("left_arm_joint_1",), states, edges, ("a",), ("g",))


def geometry(skill: Skill) -> Any:
    """Everything about a skill but its visits and revision."""
    return (
        skill.features,
        [(s.id, dict(s.values), s.end_effector, dict(s.extras)) for s in skill.states.values()],
        [(e.source, e.target, e.count, e.action) for e in skill.transitions],
        skill.initiate_states,
        skill.goal_states,
        skill.path(),
        skill.keyframe_positions(),
    )


def visits(skill: Skill) -> tuple[dict[str, int], list[int]]:
    return {s.id: s.visits for s in skill.states.values()}, [e.visits for e in skill.transitions]


def no_temporaries(folder: Path) -> None:
    assert [p.name for p in folder.iterdir() if p.name.endswith(".tmp")] == []


# --- counting an execution (pure) ------------------------------------------------------------


def test_an_execution_counts_its_states_and_transitions_and_nothing_else() -> None:
    skill = branching()
    assert skill.path() == ("a", "b", "g")
    once = count_execution(skill, skill.path())
    assert visits(once) == ({"a": 1, "b": 1, "c": 0, "g": 1, "x": 0}, [1, 0, 1, 0])
    thrice = count_execution(once, ["a", "c", "g"], times=3)
    assert visits(thrice) == ({"a": 4, "b": 1, "c": 3, "g": 4, "x": 0}, [1, 3, 1, 3])
    assert geometry(thrice) == geometry(skill)
    assert thrice.revision == skill.revision == 0
    assert visits(skill) == ({"a": 0, "b": 0, "c": 0, "g": 0, "x": 0}, [0, 0, 0, 0])


def test_a_route_through_a_state_twice_counts_it_twice() -> None:
    states = {sid: SkillState(sid, {}) for sid in "abc"}
    edges = (Transition("a", "b"), Transition("b", "a"), Transition("b", "c"))
    skill = Skill("Loop", (), states, edges, ("a",), ("c",))
    looped = count_execution(skill, ["a", "b", "a", "b", "c"])
    assert visits(looped) == ({"a": 2, "b": 2, "c": 1}, [2, 1, 1])


def test_of_parallel_edges_the_strongest_is_the_one_taken() -> None:
    states = {sid: SkillState(sid, {}) for sid in "ab"}
    edges = (Transition("a", "b", 1.0, "SAFESEARCH"), Transition("a", "b", 3.0, "HOLD"))
    skill = Skill("Twin", (), states, edges, ("a",), ("b",))
    assert visits(count_execution(skill, ["a", "b"]))[1] == [0, 1]


def test_counting_never_changes_the_path_even_where_counts_would() -> None:
    # Without a reachable goal the path is the longest strong chain, and reinforcing the
    # transition counts along it makes a longer one: visits are kept apart for this reason.
    states = {sid: SkillState(sid, {}) for sid in ["s0", "s1", "s2", "s3"]}
    edges = tuple(
        Transition(a, b, c)
        for a, b, c in [
            ("s0", "s2", 1.0),
            ("s0", "s3", 2.0),
            ("s1", "s0", 3.0),
            ("s1", "s3", 2.0),
            ("s3", "s0", 1.0),
            ("s3", "s2", 1.0),
        ]
    )
    skill = Skill("NoGoal", (), states, edges, ("s0",))
    played = skill.path()
    assert played == ("s0", "s3")
    assert reinforce(skill, played).path() != played
    counted = skill
    for _ in range(5):
        counted = count_execution(counted, played)
    assert counted.path() == played
    assert geometry(counted) == geometry(skill)


@pytest.mark.parametrize("path", LAB_FILES, ids=lambda p: p.stem)
def test_counting_lab_skills_keeps_their_geometry_and_path(path: Path) -> None:
    skill = import_shl(path)
    counted = count_execution(count_execution(skill, skill.path()), skill.path(), times=4)
    assert geometry(counted) == geometry(skill)
    played = set(skill.path())
    assert {s.id: s.visits for s in counted.states.values()} == {
        sid: 5 if sid in played else 0 for sid in skill.states
    }


@pytest.mark.parametrize(
    ("states", "message"),
    [
        ([], "at least one state"),
        ("ab", "expected a sequence of state ids, got one string"),
        (["a", "zz"], "state 1 of the execution, 'zz', is not one of its 5 states"),
        (["a", 3], "state 1 of the execution, 3, is not one of"),
        (["b", "g"], "starts at an initiate state ['a'], not at 'b'"),
        (["a", "g"], "no transition 'a' -> 'g'"),
        (["a", "b", "g", "x"], "state 3 of the execution, 'x', does not follow 'g'"),
    ],
)
def test_a_route_that_is_not_a_path_of_the_graph_is_refused(
    states: Sequence[Any], message: str
) -> None:
    skill = branching()
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        count_execution(skill, states)


@pytest.mark.parametrize("times", [0, -1, True, 1.5, "2"])
def test_times_must_be_a_whole_number_of_at_least_one(times: Any) -> None:
    with pytest.raises(ValueError, match=r"times must be a whole number >= 1"):
        count_execution(branching(), ["a", "b"], times)


@pytest.mark.parametrize("bad", [-1, 1.0, True])
def test_visit_counts_and_revisions_are_whole_numbers(bad: Any) -> None:
    with pytest.raises(SkillError, match=r"state 'a': visits must be a whole number >= 0"):
        SkillState("a", {}, visits=bad)
    states = {"a": SkillState("a", {})}
    with pytest.raises(SkillError, match=r"'a' -> 'a': visits must be a whole number >= 0"):
        Skill("S", (), states, (Transition("a", "a", visits=bad),))
    with pytest.raises(SkillError, match=r"skill 'S': revision must be a whole number >= 0"):
        Skill("S", (), states, revision=bad)


# --- the formats -----------------------------------------------------------------------------


def test_a_skill_never_executed_has_the_document_it_always_had() -> None:
    document = skill_to_dict(branching())
    assert "revision" not in document
    assert all("visits" not in entry for entry in document["states"] + document["transitions"])


def test_visits_and_revision_round_trip_through_the_library_format() -> None:
    skill = count_execution(branching(), ["a", "b", "g"], times=2)
    document = skill_to_dict(Skill(**{**_fields(skill), "revision": 7}))
    assert list(document)[:3] == ["format", "version", "revision"]
    assert document["version"] == 1
    assert document["revision"] == 7
    assert document["states"][0]["visits"] == 2
    assert "visits" not in document["states"][2]
    assert document["transitions"][0] == {
        "source": "a",
        "target": "b",
        "count": 2.0,
        "action": "SAFESEARCH",
        "visits": 2,
    }
    back = skill_from_dict(json.loads(json.dumps(document)))
    assert back.revision == 7
    assert visits(back) == visits(skill)


def _fields(skill: Skill) -> dict[str, Any]:
    return {name: getattr(skill, name) for name in Skill.__dataclass_fields__}


def test_files_without_counts_load_with_zero_visits() -> None:
    shipped = shipped_library()
    for name in shipped.names():
        skill = shipped.load(name)
        assert skill.revision == 0
        assert set(visits(skill)[0].values()) <= {0}
        assert set(visits(skill)[1]) <= {0}
    lab_skill = import_shl(lab("LeftPickup.skill"))
    assert lab_skill.revision == 0
    assert set(visits(lab_skill)[0].values()) == {0}


@pytest.mark.parametrize(
    ("where", "value", "message"),
    [
        (["revision"], -1, "revision: expected a whole number >= 0, got -1"),
        (["revision"], "2", "revision: expected a whole number >= 0, got a string '2'"),
        (["states", 0, "visits"], 1.5, r"states\[0\]\.visits: expected a whole number >= 0"),
        (["transitions", 1, "visits"], True, r"transitions\[1\]\.visits: expected a whole"),
    ],
)
def test_bad_counts_in_a_file_are_refused_naming_the_field(
    where: list[Any], value: Any, message: str
) -> None:
    document = skill_to_dict(branching())
    target: Any = document
    for key in where[:-1]:
        target = target[key]
    target[where[-1]] = value
    with pytest.raises(SkillError, match=message):
        skill_from_dict(document, "Branch.json")


def test_the_lab_format_keeps_frequencies_and_has_no_place_for_visits() -> None:
    skill = import_shl(lab("LeftPickup.skill"))
    counted = count_execution(skill, skill.path(), times=3)
    assert dumps_shl(counted) == dumps_shl(skill) == lab("LeftPickup.skill").read_text()


# --- the library -----------------------------------------------------------------------------


@pytest.fixture
def library(tmp_path: Path) -> SkillLibrary:
    folder = SkillLibrary(tmp_path / "lib")
    folder.save(branching())
    return folder


def test_reinforce_stores_the_counts_and_raises_the_revision_by_one(
    library: SkillLibrary,
) -> None:
    first = library.reinforce("Branch", ["a", "b", "g"])
    assert first.revision == 1
    assert library.load("Branch") == first
    second = library.reinforce("Branch", ["a", "c", "g"], times=2)
    assert second.revision == 2
    assert library.load("Branch") == second
    assert visits(second) == ({"a": 3, "b": 1, "c": 2, "g": 3, "x": 0}, [1, 2, 1, 2])
    assert geometry(second) == geometry(branching())
    assert library.names() == ["Branch"]
    assert library.lock_path("Branch").is_file()
    no_temporaries(library.directory)


def test_two_library_objects_taking_turns_lose_no_update(library: SkillLibrary) -> None:
    other = SkillLibrary(library.directory)
    for k in range(6):
        (library if k % 2 else other).reinforce("Branch", ["a", "b", "g"])
    stored = library.load("Branch")
    assert stored.revision == 6
    assert stored.states["b"].visits == 6


def test_a_reinforcement_waits_for_one_in_progress_and_builds_on_it(
    library: SkillLibrary, monkeypatch: pytest.MonkeyPatch
) -> None:
    other = SkillLibrary(library.directory)
    second: list[threading.Thread] = []
    count = library_module.count_execution

    def count_then_let_the_other_start(skill: Skill, states: Any, times: int = 1) -> Skill:
        counted = count(skill, states, times)
        if not second:  # the first update holds the lock here, between its read and its write
            thread = threading.Thread(target=other.reinforce, args=("Branch", ["a", "c", "g"]))
            second.append(thread)
            thread.start()
            thread.join(timeout=0.5)
            assert thread.is_alive(), "the second update ran while the first held the lock"
        return counted

    monkeypatch.setattr(library_module, "count_execution", count_then_let_the_other_start)
    library.reinforce("Branch", ["a", "b", "g"])
    second[0].join(timeout=30)
    assert not second[0].is_alive()
    stored = library.load("Branch")
    assert stored.revision == 2
    assert visits(stored) == ({"a": 2, "b": 1, "c": 1, "g": 2, "x": 0}, [1, 1, 1, 1])


def test_concurrent_reinforcements_through_many_objects_all_count(library: SkillLibrary) -> None:
    def work() -> None:
        mine = SkillLibrary(library.directory)
        for _ in range(10):
            mine.reinforce("Branch", ["a", "b", "g"])

    threads = [threading.Thread(target=work) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=60)
    stored = library.load("Branch")
    assert stored.revision == 40
    assert stored.states["a"].visits == 40
    no_temporaries(library.directory)


def test_a_failed_write_leaves_the_old_file_and_releases_the_lock(
    library: SkillLibrary, monkeypatch: pytest.MonkeyPatch
) -> None:
    library.reinforce("Branch", ["a", "b", "g"])
    path = library.path("Branch")
    before = path.read_bytes()

    def broken_replace(src: str, dst: str) -> None:
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk on fire"):
        library.reinforce("Branch", ["a", "b", "g"])
    monkeypatch.undo()
    assert path.read_bytes() == before
    no_temporaries(library.directory)
    assert library.reinforce("Branch", ["a", "b", "g"]).revision == 2


@pytest.mark.parametrize(
    ("name", "states", "times", "error", "message"),
    [
        ("Nope", ["a"], 1, UnknownSkillError, "no skill 'Nope' in"),
        ("Branch", ["a", "g"], 1, ValueError, "no transition 'a' -> 'g'"),
        ("Branch", ["b"], 1, ValueError, "starts at an initiate state"),
        ("Branch", ["a", "b"], 0, ValueError, "times must be a whole number >= 1"),
        ("../x", ["a"], 1, SkillError, "cannot be a file name"),
    ],
)
def test_bad_input_is_refused_and_writes_nothing(
    library: SkillLibrary,
    name: str,
    states: list[str],
    times: int,
    error: type[Exception],
    message: str,
) -> None:
    before = {p.name: p.read_bytes() for p in library.directory.iterdir()}
    with pytest.raises(error, match=message):
        library.reinforce(name, states, times)
    assert {p.name: p.read_bytes() for p in library.directory.iterdir()} == before


def test_an_unknown_skill_is_a_value_error_and_a_key_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no skill 'Nope'") as caught:
        SkillLibrary(tmp_path / "none").reinforce("Nope", ["a"])
    assert isinstance(caught.value, SkillNotFoundError)
    assert isinstance(caught.value, KeyError)
    assert not (tmp_path / "none").exists()


def test_the_shipped_library_refuses_to_be_reinforced() -> None:
    shipped = shipped_library()
    skill = shipped.load("pickup_red")
    before = shipped.path("pickup_red").read_bytes()
    with pytest.raises(PermissionError, match=r"cannot reinforce skill 'pickup_red'.*read-only"):
        shipped.reinforce("pickup_red", skill.path())
    with pytest.raises(PermissionError, match="read-only"):
        shipped.adopt("pickup_red")
    assert shipped.path("pickup_red").read_bytes() == before
    assert not shipped.lock_path("pickup_red").exists()


def test_adopt_copies_a_shipped_skill_in_once(tmp_path: Path) -> None:
    mine = SkillLibrary(tmp_path / "mine")
    copied = mine.adopt("pickup_red")
    assert copied == shipped_library().load("pickup_red")
    assert mine.load("pickup_red") == copied
    counted = mine.reinforce("pickup_red", copied.path())
    assert mine.adopt("pickup_red") == counted  # one already here is kept, counts and all
    with pytest.raises(UnknownSkillError, match=r"no skill 'Nope' in .* or in .*skills"):
        mine.adopt("Nope")
    assert mine.names() == ["pickup_red"]


def test_reinforce_from_a_source_copies_and_counts_in_one_write(tmp_path: Path) -> None:
    mine = SkillLibrary(tmp_path / "mine")
    shipped = shipped_library()
    route = shipped.load("place_red").path()
    with pytest.raises(UnknownSkillError):
        mine.reinforce("place_red", route)
    stored = mine.reinforce("place_red", route, source=shipped)
    assert stored.revision == 1
    assert [stored.states[s].visits for s in route] == [1] * len(route)
    assert mine.load("place_red") == stored
    assert mine.reinforce("place_red", route, source=shipped).revision == 2
