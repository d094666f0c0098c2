"""``cobench skill import|list|show`` as a user runs them (subprocesses, a private data dir)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from labdata import FILES, lab

from cobench.skills.library import SkillLibrary
from cobench.skills.shl import import_shl


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    """The environment with the per-user folders inside ``tmp_path`` (never the real home)."""
    return {
        **os.environ,
        "XDG_DATA_HOME": str(tmp_path / "xdg"),
        "HOME": str(tmp_path / "home"),
    }


def cobench(env: dict[str, str], *args: str | Path) -> subprocess.CompletedProcess[str]:
    """Run ``cobench ARGS`` to completion with this interpreter."""
    command = [sys.executable, "-m", "cobench", *map(str, args)]
    return subprocess.run(command, capture_output=True, text=True, timeout=60, env=env)


def test_import_list_show(tmp_path: Path, env: dict[str, str]) -> None:
    library = tmp_path / "lib"
    paths = FILES or [lab("LeftPickup.skill")]
    done = cobench(env, "skill", "import", *paths, "--library", library)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    lines = done.stdout.splitlines()
    assert len(lines) == len(paths)
    assert any(
        line.startswith("imported LeftPickup: 7 features, 3 states, 1 goal states -> ")
        for line in lines
    )
    assert sorted(p.stem for p in library.iterdir()) == sorted(p.stem for p in paths)
    assert not (tmp_path / "xdg").exists(), "--library keeps the user's library untouched"

    listed = cobench(env, "skill", "list", "--library", library)
    assert listed.returncode == 0, listed.stderr
    header, *rows = listed.stdout.splitlines()
    assert header.split() == ["NAME", "FEATURES", "STATES", "GOALS", "FROM"]
    assert [row.split()[0] for row in rows] == sorted(p.stem for p in paths)
    assert next(r for r in rows if r.startswith("LeftPickup ")).split()[1:4] == ["7", "3", "1"]

    as_json = json.loads(cobench(env, "skill", "list", "--library", library, "--json").stdout)
    entry = next(e for e in as_json if e["name"] == "GripperTest")
    assert entry["features"] == 2
    assert entry["states"] == 2
    assert entry["goal_states"] == 1

    skill = import_shl(lab("GripperTest.skill"))
    shown = cobench(env, "skill", "show", "GripperTest", "--library", library)
    assert shown.returncode == 0, shown.stderr
    text = shown.stdout
    assert "features (2): left_arm_finger_l, left_arm_finger_r" in text
    assert f"path (2): {' -> '.join(skill.path())}" in text
    assert "left_arm_finger_r  0.0015478" in text
    assert "transitions (2):" in text
    first, goal = skill.path()
    assert f"{first} -> {first}  count 2  SAFESEARCH" in text

    detail = json.loads(
        cobench(env, "skill", "show", "GripperTest", "--library", library, "--json").stdout
    )
    assert detail["path"] == list(skill.path())
    assert detail["file"] == str(library / "GripperTest.json")
    assert detail["skill"]["features"] == list(skill.features)
    assert detail["skill"]["states"][1]["values"] == dict(skill.states[goal].values)
    assert [t["count"] for t in detail["skill"]["transitions"]] == [2.0, 1.0]


def test_the_user_library_is_the_default(tmp_path: Path, env: dict[str, str]) -> None:
    done = cobench(env, "skill", "import", lab("StandUp.skill"), "--prefix", "GLaDOS=right_arm")
    assert done.returncode == 0, done.stderr
    user = tmp_path / "xdg" / "cobench" / "skills"
    assert (user / "StandUp.json").is_file()
    assert SkillLibrary(user).load("StandUp").features[0] == "right_arm_joint_1"
    listed = cobench(env, "skill", "list")
    assert listed.returncode == 0, listed.stderr
    assert any(line.split()[0] == "StandUp" for line in listed.stdout.splitlines()[1:])
    shown = cobench(env, "skill", "show", "StandUp")
    assert shown.returncode == 0, shown.stderr
    assert "right_arm_joint_1" in shown.stdout


def test_a_broken_file_imports_nothing(tmp_path: Path, env: dict[str, str]) -> None:
    broken = tmp_path / "Broken.skill"
    document = json.loads(lab("LeftPickup.skill").read_text(encoding="utf-8"))
    document["StateGraph"]["InternalStates"][0]["RobotVector"]["GLaDOS_joint_2"] = "high"
    broken.write_text(json.dumps(document))
    library = tmp_path / "lib"
    done = cobench(env, "skill", "import", lab("StandUp.skill"), broken, "--library", library)
    assert done.returncode == 2
    assert done.stdout == ""
    assert str(broken) in done.stderr
    assert "StateGraph.InternalStates[0].RobotVector.GLaDOS_joint_2: expected a number" in (
        done.stderr
    )
    assert "Traceback" not in done.stderr
    assert not library.exists() or list(library.iterdir()) == []


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["skill", "import", "{missing}"], "no such file"),
        (["skill", "import", "{lab}", "--prefix", "GLaDOS"], "expected LAB=ARM"),
        (["skill", "import", "{lab}", "--prefix", "Other=left_arm"], "unknown sensor"),
        (["skill", "show", "Nope"], "no skill 'Nope'"),
        (["skill", "show", "../../etc/passwd"], "cannot be a file name"),
        (["skill"], "required"),
        (["skill", "import"], "required"),
    ],
)
def test_bad_input_exits_2_with_a_message(
    args: list[str], message: str, tmp_path: Path, env: dict[str, str]
) -> None:
    filled = [a.format(missing=tmp_path / "missing.skill", lab=lab("StandUp.skill")) for a in args]
    done = cobench(env, *filled, "--library", tmp_path / "lib") if len(args) > 2 else None
    if done is None:
        done = cobench(env, *filled)
    assert done.returncode == 2
    assert message in done.stderr
    assert "Traceback" not in done.stderr


def test_a_different_skill_needs_force(tmp_path: Path, env: dict[str, str]) -> None:
    library = tmp_path / "lib"
    assert (
        cobench(env, "skill", "import", lab("StandUp.skill"), "--library", library).returncode == 0
    )
    again = cobench(
        env,
        "skill",
        "import",
        lab("StandUp.skill"),
        "--prefix",
        "GLaDOS=right_arm",
        "--library",
        library,
    )
    assert again.returncode == 2
    assert "--force" in again.stderr
    forced = cobench(
        env,
        "skill",
        "import",
        lab("StandUp.skill"),
        "--prefix",
        "GLaDOS=right_arm",
        "--library",
        library,
        "--force",
    )
    assert forced.returncode == 0, forced.stderr
    assert SkillLibrary(library).load("StandUp").features[0] == "right_arm_joint_1"


def test_an_empty_library(tmp_path: Path, env: dict[str, str]) -> None:
    done = cobench(env, "skill", "list", "--library", tmp_path / "empty")
    assert done.returncode == 0
    assert done.stdout.startswith("no skills in ")
    assert json.loads(cobench(env, "skill", "list", "--library", tmp_path, "--json").stdout) == []


def test_the_commands_are_listed(env: dict[str, str]) -> None:
    done = cobench(env, "--help")
    assert done.returncode == 0
    assert "skill" in done.stdout
    helped = cobench(env, "skill", "--help")
    assert all(action in helped.stdout for action in ("import", "list", "show"))


def test_list_reports_a_broken_library_file(tmp_path: Path, env: dict[str, str]) -> None:
    library = tmp_path / "lib"
    assert (
        cobench(env, "skill", "import", lab("StandUp.skill"), "--library", library).returncode == 0
    )
    (library / "Broken.json").write_text('{"format": "cobench.skill", "version": 1}')
    done = cobench(env, "skill", "list", "--library", library)
    assert done.returncode == 2
    assert "Broken.json: name: missing" in done.stderr
    assert [line.split()[0] for line in done.stdout.splitlines()[1:]] == ["StandUp"]
