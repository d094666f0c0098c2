"""The skill reinforcer on a real executive's events (fake arms, the construction task and the
shipped skills): confirmed executions are counted into a library in ``tmp_path``, others not."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_executive import Rig

from cobench.runtime.executive.reinforce import SkillReinforcer
from cobench.skills.library import SkillLibrary, shipped_library


def peer_run(verdict: bool | None, until: str = "push_blue") -> Rig:
    """A peer that runs the blue role (the other agent works at the red block) until
    ``until`` is done, every goal check answering ``verdict``."""
    rig = Rig("peer", confirm=lambda node: verdict)
    rig.run_until("skill_done", until, rig.force_on("pickup_red"))
    return rig


def test_confirmed_executions_are_counted_along_their_played_paths(tmp_path: Path) -> None:
    rig = peer_run(True, until="rest_join")
    assert [e["node"] for e in rig.events if e["type"] == "skill_done"] == [
        "locate_blue",
        "push_blue",
        "rest_join",
    ]
    library = SkillLibrary(tmp_path / "lib")
    reinforcer = SkillReinforcer(library, rig.plans)
    stored = reinforcer.observe(rig.events)
    assert [s.name for s in stored] == ["locate_blue", "push_blue", "rest"]
    assert library.names() == ["locate_blue", "push_blue", "rest"]
    shipped = shipped_library()
    for name in library.names():
        skill, original = library.load(name), shipped.load(name)
        assert skill.revision == 1
        assert skill.path() == original.path()
        assert {s.id: s.visits for s in skill.states.values()} == {
            sid: int(sid in original.path()) for sid in original.states
        }
        assert [dict(s.values) for s in skill.states.values()] == [
            dict(s.values) for s in original.states.values()
        ]
    # rest_join plays ``rest`` retargeted to the right arm; the stored skill keeps the left's.
    assert rig.plans["rest_join"].skill.features != library.load("rest").features
    assert library.load("rest").features == shipped.load("rest").features

    more = peer_run(True, until="locate_blue")
    assert [s.revision for s in reinforcer.observe(more.events)] == [2]
    assert library.load("locate_blue").states[more.plans["locate_blue"].skill.path()[0]].visits == 2


def test_a_skill_done_without_a_world_check_is_not_counted(tmp_path: Path) -> None:
    rig = peer_run(None)
    assert [e["goal_confirmed"] for e in rig.events if e["type"] == "skill_done"] == [None, None]
    library = SkillLibrary(tmp_path / "lib")
    assert SkillReinforcer(library, rig.plans).observe(rig.events) == []
    assert not library.directory.exists()


def test_a_goal_that_does_not_hold_is_not_counted(tmp_path: Path) -> None:
    rig = Rig("peer", confirm=lambda node: False)
    seen = rig.run_until("goal_unconfirmed", "locate_blue", rig.force_on("pickup_red"))
    assert "skill_done" not in {e["type"] for e in rig.events}
    unconfirmed = {**seen, "type": "skill_done", "goal_confirmed": False}
    library = SkillLibrary(tmp_path / "lib")
    assert SkillReinforcer(library, rig.plans).observe([*rig.events, unconfirmed]) == []
    assert not library.directory.exists()


def test_a_confirmed_done_for_a_node_without_a_plan_is_refused(tmp_path: Path) -> None:
    rig = peer_run(True, until="locate_blue")
    done = next(e for e in rig.events if e["type"] == "skill_done")
    library = SkillLibrary(tmp_path / "lib")
    plans = {n: p for n, p in rig.plans.items() if n != "locate_blue"}
    with pytest.raises(ValueError, match="skill_done for node 'locate_blue', which has no plan"):
        SkillReinforcer(library, plans).observe([done])
    assert not library.directory.exists()


def test_the_shipped_library_cannot_be_the_target(tmp_path: Path) -> None:
    with pytest.raises(PermissionError, match="read-only"):
        SkillReinforcer(shipped_library(), {})
