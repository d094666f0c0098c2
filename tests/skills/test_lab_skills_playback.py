"""The authors' 26 lab skills (``tests/data/shl-skills``) played on our
simulated left arm.

A file *plays* when its values are within our joint and finger limits, the executor reaches
every keyframe of its path (within 0.05 rad), and the arm touches nothing but itself on the
way (no table, block or other arm). Every file that does not is listed in
``CANNOT_PLAY`` with the reason, so a change that breaks (or fixes) one fails here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
from labdata import EXPECTED_FILES, FILES, LAB_SKILLS

from cobench.sim.workbench import Workbench
from cobench.skills.executor import ExecutionState, SkillExecutor, check_playable
from cobench.skills.features import feature_arm
from cobench.skills.model import Skill
from cobench.skills.shl import import_shl

ARM = "left_arm"
TIMEOUT = 60.0
"""Simulated seconds any one file may take (the longest takes about 19 s)."""

CANNOT_PLAY = {
    # Its last two keyframes put link_3's origin 2 cm above the table top: the lab's arm stood
    # on the youBot's base, higher than ours on the table, and bent over to a lower surface.
    "FaceRightBendOverPickUp.skill": "left_arm_link_3 touches table",
}
"""Lab files that cannot play on our arm, with (a part of) the reason."""


def lab_files() -> list[Path]:
    if not FILES:
        pytest.fail(
            f"the lab skills are missing: expected {EXPECTED_FILES} .skill files in {LAB_SKILLS}"
        )
    return FILES


@dataclass
class Outcome:
    skill: Skill
    state: ExecutionState
    visited: tuple[str, ...]
    reasons: list[str]


def play(bench: Workbench, skill: Skill) -> Outcome:
    """Play ``skill`` on the left arm of a reset bench, noting what the arm touches."""
    reasons = check_playable(skill)
    if reasons:
        return Outcome(skill, ExecutionState.IDLE, (), reasons)
    bench.reset(0)
    model, mujoco = bench.model, bench.mujoco

    def body(geom: int) -> str:
        return str(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[geom])))

    executor = SkillExecutor(bench.arm(ARM))
    executor.start(skill, bench.time)
    touched: set[str] = set()
    while executor.active and bench.time < TIMEOUT:
        bench.step(0.01)
        executor.update(bench.time)
        for contact in bench.data.contact[: bench.data.ncon]:
            a, b = body(contact.geom1), body(contact.geom2)
            if a.startswith(ARM) != b.startswith(ARM):
                mine, other = (a, b) if a.startswith(ARM) else (b, a)
                touched.add(f"{mine} touches {other}")
    if executor.state is not ExecutionState.DONE:
        reasons.append(f"{executor.state.value}: {executor.reason}")
    reasons.extend(sorted(touched))
    return Outcome(skill, executor.state, executor.visited, reasons)


@pytest.fixture(scope="module")
def outcomes() -> dict[str, Outcome]:
    bench = Workbench(seed=0)
    return {path.name: play(bench, import_shl(path)) for path in lab_files()}


def test_the_26_lab_files_import_onto_the_left_arm_within_our_limits() -> None:
    files = lab_files()
    assert len(files) == 26, [f.name for f in files]
    for path in files:
        skill = import_shl(path)
        assert feature_arm(skill.features) == ARM, path.name
        assert check_playable(skill) == [], path.name
        assert skill.path(), f"{path.name} has a path to play"


@pytest.mark.slow
def test_exactly_the_expected_lab_files_cannot_play(outcomes: dict[str, Outcome]) -> None:
    failing = {name: o.reasons for name, o in outcomes.items() if o.reasons}
    assert set(failing) == set(CANNOT_PLAY), failing
    for name, part in CANNOT_PLAY.items():
        assert any(part in reason for reason in failing[name]), (name, failing[name])


@pytest.mark.slow
def test_every_lab_file_reaches_every_keyframe_of_its_path(outcomes: dict[str, Outcome]) -> None:
    for name, outcome in outcomes.items():
        assert outcome.state is ExecutionState.DONE, (name, outcome.reasons)
        assert outcome.visited == outcome.skill.path(), name
