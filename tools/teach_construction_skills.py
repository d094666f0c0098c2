"""The construction task's skills, taught in simulation as a person would teach them.

``train_construction_skills(bench)`` poses the arms of a workbench at its start layout through
IK (as a person jogs the simulated arm in the UI) and sets keyframes with the
``KinestheticTrainer``; ``main()`` writes the result to ``src/cobench/data/skills/`` (the
skills the package ships). The skills, and which arm does each:

- ``locate_blue`` (right arm, relative to ``blue_block``): above blue on the side away from
  green, then down beside it, gripper open, ready to push. Blue starts on the right arm's
  side, and the right arm reaches the whole push line (the left one does not reach blue).
- ``push_blue`` (right arm): against blue's far face (relative to ``blue_block``), half way to
  the join, at the join (blue touching green), then up and back out of the way (these three
  relative to ``green_block``, so the push ends against green wherever green is). It pushes
  with the outer face of one open finger, the fingers lined up along the push: two closed
  fingers flat on the block would count as a grasp for the simulator's weld assist.
- ``pickup_red`` (left arm): gripper open above ``red_block``, down around it, closed, then
  lifted. The first three keyframes are relative to red; the lift is joints only, since once
  the gripper holds red an offset from red says nothing about where to go.
- ``place_red`` (left arm, relative to ``green_block``): over the joined bases, down onto
  them, gripper open, up. Green is the reference because the push brings blue to green, so
  the bases' middle is half a base from green's centre towards blue; green does not move.
- ``rest`` (left arm, joints only): back to ``layout.REST_POSE``. It is joint-space only, so
  ``cobench.skills.features.retarget(skill, "right_arm")`` plays it on the right arm.

Run with ``python tools/teach_construction_skills.py [--out DIR]``.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.robot.youbot import YOUBOT_ARM
from cobench.scene import layout, predicates
from cobench.sim import reach
from cobench.sim.skill_world import BenchWorld, world_solver
from cobench.sim.workbench import Workbench
from cobench.skills.executor import ExecutionState, SkillExecutor
from cobench.skills.features import arm_features, feature_arm, relative_features, retarget
from cobench.skills.model import Skill
from cobench.skills.trainer import KinestheticTrainer

FloatArray = NDArray[np.float64]

__all__ = [
    "PLACE_ARM",
    "PUSH_ARM",
    "SKILL_ARMS",
    "SKILL_NAMES",
    "construction_done",
    "main",
    "play",
    "play_construction",
    "train_construction_skills",
]

PUSH_ARM = "right_arm"
"""The arm that locates and pushes blue (blue starts on its side)."""
PLACE_ARM = "left_arm"
"""The arm that picks up and places red (red starts on its side)."""

SKILL_NAMES = ("locate_blue", "push_blue", "pickup_red", "place_red", "rest")
"""The construction task's skills, in the order one robot would run them."""

SKILL_ARMS = {
    "locate_blue": PUSH_ARM,
    "push_blue": PUSH_ARM,
    "pickup_red": PLACE_ARM,
    "place_red": PLACE_ARM,
    "rest": PLACE_ARM,
}
"""The arm each skill was taught on."""

OPEN = YOUBOT_ARM.finger_max
BASE = layout.BASE_HALF
RED = layout.block("red_block").half_size

PUSH_FACE = YOUBOT_ARM.finger_gap + OPEN + YOUBOT_ARM.finger_size[1] + BASE[0]
"""TCP to blue's centre (along x) when the outer face of an open finger touches blue (m)."""

PUSH_FINGERS = (1.0, 0.0, 0.0)
"""The fingers close along x when pushing: one finger leads along the push."""
GRASP_FINGERS = (0.0, 1.0, 0.0)
"""The fingers close across red's width."""

ON_BASES = np.array([BASE[0], 0.0, BASE[2] + RED[2]])
"""Red's centre resting across the joined bases, from green's centre (m)."""


def _up(point: ArrayLike, dz: float) -> FloatArray:
    return np.asarray(point, dtype=np.float64) + np.array([0.0, 0.0, dz], dtype=np.float64)


def _pose(
    bench: Workbench, arm: str, point: ArrayLike, fingers: ArrayLike, seconds: float = 1.0
) -> None:
    """Move ``arm``'s TCP to ``point`` (as a person posing it) and wait for it to settle."""
    target = np.asarray(point, dtype=np.float64)
    result = reach.solve_world(bench, arm, target, fingers_across=fingers)
    if not result.converged:
        raise RuntimeError(f"{arm} cannot reach {np.round(target, 3).tolist()} to teach it")
    reach.move(bench, arm, result.q, seconds, settle=0.2)


def train_construction_skills(bench: Workbench) -> dict[str, Skill]:
    """Teach the five construction skills on ``bench`` (a workbench at its start layout) and
    return them by name. The bench ends with the structure built."""
    world = BenchWorld(bench)
    skills: dict[str, Skill] = {}
    push = KinestheticTrainer(bench.arm(PUSH_ARM), world)
    joints = arm_features(PUSH_ARM)
    blue0 = bench.block_position("blue_block")
    green = bench.block_position("green_block")

    reach.grip(bench, PUSH_ARM, OPEN)
    push.start("locate_blue", (*joints, *relative_features("blue_block")), "blue_block")
    for offset in ((PUSH_FACE + 0.02, 0.0, 0.08), (PUSH_FACE + 0.015, 0.0, 0.0)):
        _pose(bench, PUSH_ARM, blue0 + np.array(offset), PUSH_FINGERS)
        push.set_keyframe()
    skills["locate_blue"] = push.finish()

    both = (*joints, *relative_features("blue_block"), *relative_features("green_block"))
    push.start("push_blue", both, "blue_block")
    _pose(bench, PUSH_ARM, blue0 + np.array([PUSH_FACE, 0.0, 0.0]), PUSH_FINGERS, 0.5)
    push.set_keyframe()
    joined = 2 * BASE[0] + PUSH_FACE  # TCP from green's centre with blue touching green
    for offset in ((joined + 0.08, 0.0, 0.0), (joined - 0.002, 0.0, 0.0), (joined + 0.03, 0, 0.1)):
        _pose(bench, PUSH_ARM, green + np.array(offset), PUSH_FINGERS, 1.5)
        push.set_keyframe(reference="green_block")
    skills["push_blue"] = push.finish()

    place = KinestheticTrainer(bench.arm(PLACE_ARM), world)
    joints = arm_features(PLACE_ARM)
    red = bench.block_position("red_block")
    reach.grip(bench, PLACE_ARM, OPEN)
    place.start("pickup_red", (*joints, *relative_features("red_block")), "red_block")
    for point in (_up(red, 0.09), red):
        _pose(bench, PLACE_ARM, point, GRASP_FINGERS, 1.5)
        place.set_keyframe()
    reach.grip(bench, PLACE_ARM, 0.0)
    place.set_keyframe()
    _pose(bench, PLACE_ARM, _up(red, 0.1), GRASP_FINGERS, 1.5)
    place.set_keyframe(reference=None)
    skills["pickup_red"] = place.finish()

    green = bench.block_position("green_block")
    top = green + ON_BASES
    place.start("place_red", (*joints, *relative_features("green_block")), "green_block")
    for point in (_up(top, 0.06), _up(top, 0.004)):
        _pose(bench, PLACE_ARM, point, GRASP_FINGERS, 1.5)
        place.set_keyframe()
    reach.grip(bench, PLACE_ARM, OPEN)
    place.set_keyframe()
    _pose(bench, PLACE_ARM, _up(top, 0.1), GRASP_FINGERS, 1.0)
    place.set_keyframe()
    skills["place_red"] = place.finish()

    place.start("rest", arm_features(PLACE_ARM, fingers=False))
    reach.move(bench, PLACE_ARM, layout.REST_POSE, 1.5, settle=0.2)
    place.set_keyframe()
    skills["rest"] = place.finish()
    return skills


def play(
    bench: Workbench,
    skill: Skill,
    arm: str | None = None,
    keyframes: Sequence[str] | None = None,
    dt: float = 0.01,
    timeout: float = 60.0,
) -> SkillExecutor:
    """Play ``skill`` on ``arm`` of ``bench`` (the skill's own arm by default; a joint-space
    skill is retargeted to another arm) until it ends, stepping the simulation ``dt`` at a
    time; returns the executor (its ``state``, ``events`` and ``reason``). An execution still
    running after ``timeout`` simulated seconds is aborted."""
    if arm is None:
        arm = feature_arm(skill.features)
        if arm is None:
            raise ValueError(f"skill {skill.name!r} names no arm; pass arm=")
    skill = retarget(skill, arm)
    executor = SkillExecutor(
        bench.arm(arm), arm=arm, world=BenchWorld(bench), solve=world_solver(bench, arm)
    )
    executor.start(skill, bench.time, keyframes)
    deadline = bench.time + timeout
    while executor.active and bench.time < deadline:
        bench.step(dt)
        executor.update(bench.time)
    if executor.active:
        executor.abort(bench.time)
    return executor


def play_construction(bench: Workbench, skills: Mapping[str, Skill]) -> dict[str, SkillExecutor]:
    """Play the construction skills in order (``rest`` on the placing arm) and return each
    skill's executor; stops at the first that does not finish."""
    runs: dict[str, SkillExecutor] = {}
    for name in SKILL_NAMES:
        runs[name] = play(bench, skills[name])
        if runs[name].state is not ExecutionState.DONE:
            break
    bench.step(0.5)
    return runs


def construction_done(bench: Workbench) -> bool:
    """Whether the bases are joined and red lies on them."""
    return predicates.construction_done(bench.state())


def default_output() -> Path:
    """``src/cobench/data/skills`` of this source tree: the shipped skills."""
    return Path(__file__).resolve().parents[1] / "data" / "skills"


def main(argv: Sequence[str] | None = None) -> int:
    """Train the construction skills on a fresh workbench and save them (one JSON each)."""
    from cobench.skills.library import SkillLibrary

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--out", type=Path, default=default_output(), help="folder to write")
    args = parser.parse_args(argv)
    bench = Workbench(seed=0)
    skills = train_construction_skills(bench)
    if not construction_done(bench):
        raise SystemExit("teaching did not build the structure; the skills were not saved")
    library = SkillLibrary(args.out)
    for skill in skills.values():
        print(library.save(skill))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
