"""``cobench skill show`` with visit counts and ``cobench skill reinforce``, through the
command line's entry point (a private data dir, never the real home)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from labdata import lab

from cobench.apps.cli.parser import main as cobench
from cobench.skills.library import SkillLibrary, shipped_library
from cobench.skills.shl import import_shl


@pytest.fixture(autouse=True)
def private_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The per-user folders inside ``tmp_path``; the user's skill library there."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    return tmp_path / "xdg" / "cobench" / "skills"


def run(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str, str]:
    status = cobench([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


def test_show_prints_the_visits_of_states_and_transitions_and_the_revision(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "lib"
    library = SkillLibrary(folder)
    library.import_shl([lab("GripperTest.skill")])
    skill = import_shl(lab("GripperTest.skill"))
    first, goal = skill.path()

    status, before, err = run(capsys, "skill", "show", "GripperTest", "--library", folder)
    assert (status, err) == (0, "")
    assert "revision: 0" in before
    assert f"  {first}  (initiate)  visits 0" in before
    assert f"  {first} -> {first}  count 2  SAFESEARCH  visits 0" in before

    library.reinforce("GripperTest", skill.path(), times=3)
    status, after, err = run(capsys, "skill", "show", "GripperTest", "--library", folder)
    assert (status, err) == (0, "")
    assert "revision: 1" in after
    assert f"  {first}  (initiate)  visits 3" in after
    assert f"  {goal}  (goal)  visits 3" in after
    assert f"  {first} -> {first}  count 2  SAFESEARCH  visits 0" in after
    assert f"  {first} -> {goal}  count 1  SAFESEARCH  visits 3" in after
    assert f"path (2): {first} -> {goal}" in after  # the lines it always had are still there
    assert "features (2): left_arm_finger_l, left_arm_finger_r" in after

    status, text, _ = run(capsys, "skill", "show", "GripperTest", "--library", folder, "--json")
    document = json.loads(text)
    assert status == 0
    assert document["skill"]["revision"] == 1
    assert [s.get("visits", 0) for s in document["skill"]["states"]] == [3, 3]


def test_reinforce_copies_a_shipped_skill_into_the_users_library(
    private_home: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    shipped = shipped_library().load("push_blue")
    status, out, err = run(capsys, "skill", "reinforce", "push_blue", "--times", "2")
    assert (status, err) == (0, "")
    assert out.startswith("reinforced push_blue (copied from the shipped skills): 2 confirmed")
    assert f"revision 1 -> {private_home / 'push_blue.json'}" in out
    stored = SkillLibrary(private_home).load("push_blue")
    assert [stored.states[s].visits for s in shipped.path()] == [2] * len(shipped.path())
    assert stored.path() == shipped.path()

    status, out, err = run(capsys, "skill", "reinforce", "push_blue")
    assert (status, err) == (0, "")
    assert "copied" not in out
    assert "revision 2" in out
    status, shown, _ = run(capsys, "skill", "show", "push_blue")
    assert "revision: 2" in shown
    assert f"  {shipped.path()[0]}  (initiate)  visits 3" in shown


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["skill", "reinforce", "Nope"], "no skill 'Nope' in"),
        (["skill", "reinforce", "push_blue", "--times", "0"], "times must be a whole number"),
        (["skill", "reinforce", "../etc"], "cannot be a file name"),
    ],
)
def test_reinforce_refuses_bad_input_and_writes_nothing(
    args: list[str],
    message: str,
    tmp_path: Path,
    private_home: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    folder = tmp_path / "lib"
    status, out, err = run(capsys, *args, "--library", folder)
    assert status == 2
    assert out == ""
    assert message in err
    assert not folder.exists()
    assert not private_home.exists()
