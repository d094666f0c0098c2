"""``cobench train``: teaching a skill on the simulated arm with text commands."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cobench.apps.cli.train import run
from cobench.runtime.training.session import CommandError, TrainingSession
from cobench.sim.workbench import Workbench
from cobench.skills.library import SkillLibrary

PICK = [
    "move -0.38 0.04 0.12 y",
    "key red_block",
    "nudge 0 0 -0.107 y",
    "key red_block",
    "grip 0",
    "key",
    "nudge 0 0 0.1",
    "key none",
]


def session(tmp_path: Path, name: str = "pick") -> TrainingSession:
    return TrainingSession(Workbench(seed=0), "left_arm", name, SkillLibrary(tmp_path))


def test_a_taught_skill_is_saved_with_its_keyframes_and_grasps(tmp_path: Path) -> None:
    teacher = session(tmp_path)
    for line in PICK:
        teacher.execute(line)
    assert teacher.bench.held() == {"left_arm": "red_block"}, "the taught grasp really holds"
    outcome = teacher.execute("finish")
    assert outcome.done
    skill = SkillLibrary(tmp_path).load("pick")
    assert skill == outcome.skill
    assert len(skill.path()) == 4
    first = skill.states[skill.path()[0]]
    assert first.values["tcp_from_red_block_z"] == pytest.approx(0.12 - 0.0125, abs=0.003)
    assert skill.is_goal(skill.path()[-1])


def test_teaching_the_same_skill_again_merges_and_reinforces(tmp_path: Path) -> None:
    for _ in range(2):
        teacher = session(tmp_path)
        for line in PICK:
            teacher.execute(line)
        teacher.execute("finish")
    skill = SkillLibrary(tmp_path).load("pick")
    assert len(skill.states) == 4, "the second demonstration reused the first one's states"
    assert all(edge.count == 2 for edge in skill.transitions)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("dance", "unknown command"),
        ("joint 7 0.1", "K from 1 to 5"),
        ("joint 2 abc", "numbers expected"),
        ("joints 1 2 3", "usage: joints"),
        ("joints 9 1 -1 1 1", "joint_1"),
        ("move 3 3 3", "cannot reach"),
        ("move 0 0 0.1 z", "along x or y"),
        ("grip 0.5", "gripper width"),
        ("key purple_block", "no object"),
        ("undo", "no keyframe"),
        ('move "unclosed', "cannot read"),
    ],
)
def test_a_bad_command_is_refused_and_changes_nothing(
    tmp_path: Path, line: str, message: str
) -> None:
    teacher = session(tmp_path)
    before = teacher.controller.joint_positions()
    with pytest.raises(CommandError, match=message):
        teacher.execute(line)
    assert np.allclose(teacher.controller.joint_positions(), before, atol=1e-4)
    assert teacher.trainer.keyframes == ()


def test_cancel_or_end_of_input_saves_nothing(tmp_path: Path) -> None:
    out = io.StringIO()
    assert run(session(tmp_path), ["move -0.38 0.04 0.12", "key", "cancel"], out) == 1
    assert run(session(tmp_path), ["move -0.38 0.04 0.12", "key"], out) == 1
    assert SkillLibrary(tmp_path).names() == []
    assert "nothing saved" in out.getvalue()


def test_cobench_train_reads_commands_from_stdin(tmp_path: Path) -> None:
    env = {**os.environ, "XDG_DATA_HOME": str(tmp_path / "home")}
    result = subprocess.run(
        [sys.executable, "-m", "cobench", "train", "pick", "--library", str(tmp_path)],
        input="\n".join([*PICK, "bogus", "finish"]) + "\n",
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert "error: unknown command 'bogus'" in result.stdout
    assert "saved as pick" in result.stdout
    assert SkillLibrary(tmp_path).names() == ["pick"]


def test_a_bad_skill_name_is_refused_before_any_teaching(tmp_path: Path) -> None:
    from cobench.skills.model import SkillError

    with pytest.raises(SkillError, match="file name"):
        session(tmp_path, name="pick red")


def test_a_failed_save_keeps_the_demonstration_for_a_retry(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    teacher = session(tmp_path)
    for line in PICK[:2]:
        teacher.execute(line)
    real_save = SkillLibrary.save

    def full_disk(self: SkillLibrary, skill: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(SkillLibrary, "save", full_disk)
    with pytest.raises(CommandError, match="type 'finish' again"):
        teacher.execute("finish")
    monkeypatch.setattr(SkillLibrary, "save", real_save)
    assert teacher.execute("finish").done
    assert SkillLibrary(tmp_path).load("pick").path()


def test_jogging_works_with_a_joint_resting_on_its_stop(tmp_path: Path) -> None:
    teacher = session(tmp_path)
    teacher.execute("joints 0 1 -1 1 5.847")
    teacher.execute("joint 4 0.1")
    assert teacher.controller.joint_positions()[3] == pytest.approx(1.1, abs=2e-3)
