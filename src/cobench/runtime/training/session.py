"""Kinesthetic training in simulation, driven by text commands: ``cobench train``.

On the real youBot a person switches the motors off and poses the arm by hand; here they jog
the simulated arm in joint space or in Cartesian space (through IK), set keyframes, and save.
Each line of input is one command; a bad command is refused with a message and changes
nothing. The same ``TrainingSession`` is what the web UI's training page will drive.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TextIO

import numpy as np

from cobench.robot.controller import validate_joint_command
from cobench.robot.youbot import YOUBOT_ARM
from cobench.scene import layout
from cobench.sim import reach
from cobench.sim.skill_world import BenchWorld
from cobench.sim.workbench import Workbench
from cobench.skills.features import arm_features, relative_features
from cobench.skills.library import SkillLibrary, check_skill_name
from cobench.skills.model import Skill, SkillError
from cobench.skills.trainer import KinestheticTrainer, TrainerError

HELP = """commands:
  joint K DELTA        jog joint K (1-5) by DELTA rad
  joints Q1 .. Q5      go to these joint angles (rad)
  move X Y Z [x|y]     put the gripper's TCP at this world point (m), approaching from above
                       (x or y: the fingers close along that world axis)
  nudge DX DY DZ [x|y] move the TCP by this much (m)
  grip WIDTH           open each finger to WIDTH m (0 closes)
  key [OBJECT|none]    set a keyframe here (relative to OBJECT, or the skill's default)
  undo                 remove the last keyframe
  show                 where the arm is and the keyframes so far
  finish               save the skill (its last keyframe is the goal) and quit
  cancel               quit without saving
  help                 this text"""


class CommandError(ValueError):
    """A command line was not understood or cannot be carried out."""


@dataclass(frozen=True, slots=True)
class Outcome:
    """What a command did: a message, and the saved skill once ``finish`` ran."""

    message: str
    done: bool = False
    skill: Skill | None = None


class TrainingSession:
    """One skill being taught on one simulated arm."""

    def __init__(
        self,
        bench: Workbench,
        arm: str,
        name: str,
        library: SkillLibrary,
        reference: str | None = None,
        fingers: bool = True,
    ) -> None:
        self.bench = bench
        self.arm = arm
        self.library = library
        check_skill_name(name)
        self.controller = bench.arm(arm)
        self.trainer = KinestheticTrainer(self.controller, BenchWorld(bench))
        self._unsaved: Skill | None = None
        existing = library.load(name) if name in library else None
        features = None
        if existing is None:
            features = arm_features(arm, fingers=fingers)
            for obj in layout.BLOCK_NAMES:
                features = (*features, *relative_features(obj))
        self.trainer.start(name, features, reference=reference, existing=existing)
        self.merging = existing is not None

    def execute(self, line: str) -> Outcome:
        """Carry out one command line; ``CommandError`` (nothing changed) if it is bad."""
        try:
            words = shlex.split(line)
        except ValueError as error:
            raise CommandError(f"cannot read {line!r}: {error}") from None
        if not words:
            return Outcome("")
        command, args = words[0].lower(), words[1:]
        handler = self._commands().get(command)
        if handler is None:
            raise CommandError(f"unknown command {command!r}; type 'help' for the list")
        try:
            return handler(args)
        except (ValueError, TrainerError, SkillError) as error:
            if isinstance(error, CommandError):
                raise
            raise CommandError(str(error)) from None

    def _commands(self) -> dict[str, Callable[[list[str]], Outcome]]:
        return {
            "joint": self._joint,
            "joints": self._joints,
            "move": self._move,
            "nudge": self._nudge,
            "grip": self._grip,
            "key": self._key,
            "undo": self._undo,
            "show": lambda args: Outcome(self.describe()),
            "finish": self._finish,
            "cancel": self._cancel,
            "help": lambda args: Outcome(HELP),
        }

    def _numbers(self, args: list[str], count: int, usage: str) -> list[float]:
        if len(args) != count:
            raise CommandError(f"usage: {usage}")
        try:
            values = [float(a) for a in args]
        except ValueError:
            raise CommandError(f"usage: {usage} (numbers expected, got {args})") from None
        if not all(np.isfinite(values)):
            raise CommandError(f"usage: {usage} (finite numbers expected)")
        return values

    def _go(self, q: np.ndarray) -> Outcome:
        target, _ = validate_joint_command(q, 0.0)
        reach.move(self.bench, self.arm, target, 0.0, settle=0.2)
        return Outcome(self.describe(brief=True))

    def _joint(self, args: list[str]) -> Outcome:
        if len(args) != 2 or not args[0].isdigit() or not 1 <= int(args[0]) <= 5:
            raise CommandError("usage: joint K DELTA  (K from 1 to 5)")
        delta = self._numbers(args[1:], 1, "joint K DELTA")[0]
        lower, upper = np.array(YOUBOT_ARM.lower), np.array(YOUBOT_ARM.upper)
        # A joint resting on its stop can read a hair past it: jog from the clipped reading.
        q = np.clip(self.controller.joint_positions(), lower, upper)
        q[int(args[0]) - 1] += delta
        return self._go(q)

    def _joints(self, args: list[str]) -> Outcome:
        return self._go(np.array(self._numbers(args, 5, "joints Q1 Q2 Q3 Q4 Q5")))

    def _move_to(self, point: np.ndarray, across: str | None) -> Outcome:
        axis = {None: None, "x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0)}.get(across, "bad")
        if axis == "bad":
            raise CommandError(f"the fingers close along x or y, not {across!r}")
        result = reach.solve_world(self.bench, self.arm, point, fingers_across=axis)
        if not result.converged:
            raise CommandError(
                f"{self.arm} cannot reach {np.round(point, 3).tolist()} "
                f"(closest {result.position_error * 1000:.0f} mm away); nothing moved"
            )
        return self._go(result.q)

    def _move(self, args: list[str]) -> Outcome:
        point = np.array(self._numbers(args[:3], 3, "move X Y Z [x|y]"))
        return self._move_to(point, self._across(args, "move X Y Z [x|y]"))

    def _nudge(self, args: list[str]) -> Outcome:
        delta = np.array(self._numbers(args[:3], 3, "nudge DX DY DZ [x|y]"))
        across = self._across(args, "nudge DX DY DZ [x|y]")
        return self._move_to(self.controller.end_effector_position() + delta, across)

    @staticmethod
    def _across(args: list[str], usage: str) -> str | None:
        if len(args) > 4:
            raise CommandError(f"usage: {usage}")
        return args[3].lower() if len(args) == 4 else None

    def _grip(self, args: list[str]) -> Outcome:
        width = self._numbers(args, 1, "grip WIDTH")[0]
        reach.grip(self.bench, self.arm, width)
        return Outcome(f"fingers at {self.controller.gripper() * 1000:.1f} mm each")

    def _key(self, args: list[str]) -> Outcome:
        if len(args) > 1:
            raise CommandError("usage: key [OBJECT|none]")
        if args:
            reference = None if args[0].lower() == "none" else args[0]
            if reference is not None and reference not in layout.BLOCK_NAMES:
                raise CommandError(
                    f"no object {reference!r}; the objects are {layout.BLOCK_NAMES} (or none)"
                )
            state = self.trainer.set_keyframe(reference)
        else:
            state = self.trainer.set_keyframe()
        return Outcome(f"keyframe {len(self.trainer.keyframes)} set ({state.id[:8]})")

    def _undo(self, args: list[str]) -> Outcome:
        self.trainer.undo()
        return Outcome(f"{len(self.trainer.keyframes)} keyframe(s) left")

    def _finish(self, args: list[str]) -> Outcome:
        skill = self._unsaved or self.trainer.finish(goal=True)
        try:
            self.library.save(skill)
        except OSError as error:  # keep the demonstration: 'finish' again once fixed
            self._unsaved = skill
            raise CommandError(
                f"could not save {skill.name}: {error}; the demonstration is kept, type "
                "'finish' again to retry"
            ) from None
        self._unsaved = None
        verb = "merged into" if self.merging else "saved as"
        return Outcome(
            f"{verb} {skill.name}: {len(skill.states)} states, path of {len(skill.path())}",
            done=True,
            skill=skill,
        )

    def _cancel(self, args: list[str]) -> Outcome:
        self.trainer.cancel()
        return Outcome("cancelled; nothing saved", done=True)

    def describe(self, brief: bool = False) -> str:
        """Where the arm is (and, unless brief, the keyframes so far)."""
        q = self.controller.joint_positions()
        tcp = self.controller.end_effector_position()
        text = (
            f"q = [{', '.join(f'{v:.3f}' for v in q)}]  "
            f"tcp = ({tcp[0]:+.3f}, {tcp[1]:+.3f}, {tcp[2]:+.3f}) m  "
            f"fingers {self.controller.gripper() * 1000:.1f} mm"
        )
        if not brief:
            text += f"\n{len(self.trainer.keyframes)} keyframe(s) set"
        return text


def run(session: TrainingSession, lines: Iterable[str], out: TextIO = sys.stdout) -> int:
    """Feed ``lines`` to the session; 0 once saved, 1 if cancelled or input ended first."""
    out.write(session.describe() + "\n")
    for line in lines:
        try:
            outcome = session.execute(line)
        except CommandError as error:
            out.write(f"error: {error}\n")
            continue
        if outcome.message:
            out.write(outcome.message + "\n")
        if outcome.done:
            return 0 if outcome.skill is not None else 1
    out.write("input ended before 'finish'; nothing saved\n")
    return 1


def main(args: argparse.Namespace) -> int:
    """``cobench train`` (arguments from the CLI's parser)."""
    from pathlib import Path

    from cobench.skills.library import default_library

    name = str(args.name)
    arm = str(args.arm)
    directory = args.library
    library = SkillLibrary(Path(directory)) if directory else default_library()
    bench = Workbench(seed=0)
    try:
        session = TrainingSession(bench, arm, name, library, reference=args.reference)
    except (SkillError, TrainerError, KeyError) as error:
        print(f"cobench train: {error}", file=sys.stderr)
        return 2
    print(f"training {name!r} on {arm}" + (" (merging)" if session.merging else ""))
    print(HELP)
    return run(session, sys.stdin)
