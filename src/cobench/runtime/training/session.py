"""Kinesthetic training in simulation: one skill being taught on one simulated arm.

On the real youBot a person switches the motors off and poses the arm by hand; here they jog
the simulated arm in joint space or in Cartesian space (through IK), set keyframes, and save.
``TrainingSession`` takes text commands (``execute``, what ``cobench train`` feeds it line by
line) and the same actions as methods (``jog_joint``, ``go_to``, ``nudge``, ``keyframe``,
``finish``, ...), which the training service calls for the web page. Either way a bad command
is refused with a ``CommandError`` and changes nothing.
"""

from __future__ import annotations

import functools
import shlex
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import ParamSpec, TypeVar

import numpy as np

from cobench.runtime.training import jogging
from cobench.scene import layout
from cobench.sim import reach
from cobench.sim.skill_world import BenchWorld
from cobench.sim.workbench import Workbench
from cobench.skills.features import arm_features, relative_features
from cobench.skills.library import SkillLibrary, check_skill_name
from cobench.skills.model import Skill, SkillError, SkillState
from cobench.skills.trainer import KinestheticTrainer, TrainerError

__all__ = ["HELP", "CommandError", "Outcome", "TrainingSession", "trackable_features"]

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

_P = ParamSpec("_P")
_R = TypeVar("_R")


class CommandError(ValueError):
    """A command line was not understood or cannot be carried out."""


@dataclass(frozen=True, slots=True)
class Outcome:
    """What a command did: a message, and the saved skill once ``finish`` ran."""

    message: str
    done: bool = False
    skill: Skill | None = None


def trackable_features(arm: str, fingers: bool = True) -> tuple[str, ...]:
    """Every feature a skill on ``arm`` can track: its joints, its fingers (if ``fingers``),
    then the TCP's offset from each block."""
    relative = (name for obj in layout.BLOCK_NAMES for name in relative_features(obj))
    return (*arm_features(arm, fingers=fingers), *relative)


def _refusing(function: Callable[_P, _R]) -> Callable[_P, _R]:
    """``function``, reporting what the arm, the trainer or the skill refuse as a
    ``CommandError``."""

    @functools.wraps(function)
    def refusing(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        try:
            return function(*args, **kwargs)
        except CommandError:
            raise
        except (ValueError, TrainerError, SkillError) as error:
            raise CommandError(str(error)) from None

    return refusing


class TrainingSession:
    """One skill being taught on one simulated arm.

    Args:
        bench: the simulated workbench the arm is on.
        arm: which of its arms is posed.
        name: the skill's name (a skill already in ``library`` is merged into).
        library: where ``finish`` saves the skill.
        reference: the default object of each keyframe (``None``: the existing skill's, or
            joints and fingers only).
        fingers: track the fingers too (when ``features`` is left out).
        features: what to track; default: ``trackable_features`` (the existing skill's own
            when merging).

    Attributes:
        name, features, reference: the skill and what its demonstration tracks.
        merging: whether the demonstration is merged into a skill already in ``library``.
        trainer: the ``KinestheticTrainer`` recording the keyframes.
    """

    def __init__(
        self,
        bench: Workbench,
        arm: str,
        name: str,
        library: SkillLibrary,
        reference: str | None = None,
        fingers: bool = True,
        features: Sequence[str] | None = None,
    ) -> None:
        self.bench = bench
        self.arm = arm
        self.library = library
        check_skill_name(name)
        self.controller = bench.arm(arm)
        self.trainer = KinestheticTrainer(self.controller, BenchWorld(bench))
        self._unsaved: Skill | None = None
        existing = library.load(name) if name in library else None
        if features is None:
            features = trackable_features(arm, fingers) if existing is None else existing.features
        self.trainer.start(name, features, reference=reference, existing=existing)
        self.name = name
        self.features = tuple(features)
        self.reference = reference
        self.merging = existing is not None

    # -- the actions ---------------------------------------------------------------------------

    @_refusing
    def jog_joint(self, joint: int, delta: float) -> Outcome:
        """Turn joint ``joint`` (1-5) by ``delta`` rad."""
        q = jogging.clipped_joints(self.controller)
        q[joint - 1] += delta
        return self._went(q)

    @_refusing
    def set_joint(self, joint: int, value: float) -> Outcome:
        """Turn joint ``joint`` (1-5) to ``value`` rad, keeping the others where they are."""
        q = jogging.clipped_joints(self.controller)
        q[joint - 1] = value
        return self._went(q)

    @_refusing
    def go_to(self, q: Sequence[float]) -> Outcome:
        """Go to the joint angles ``q`` (rad)."""
        return self._went(np.array(q))

    @_refusing
    def move_to(self, point: Sequence[float], across: str | None = None) -> Outcome:
        """Put the TCP at the world ``point`` (m), approaching from above; ``across``
        (``"x"`` or ``"y"``): the world axis the fingers close along."""
        return self._went(jogging.reach_point(self.bench, self.arm, np.array(point), across))

    @_refusing
    def nudge(self, delta: Sequence[float], across: str | None = None) -> Outcome:
        """Move the TCP by ``delta`` (world, m), approaching from above as ``move_to``."""
        point = self.controller.end_effector_position() + np.array(delta)
        return self._went(jogging.reach_point(self.bench, self.arm, point, across))

    @_refusing
    def step(self, delta: Sequence[float]) -> Outcome:
        """Move the TCP by ``delta`` (world, m) keeping the gripper's orientation where it
        can: see ``jogging.steady_step``."""
        return self._went(jogging.steady_step(self.bench, self.arm, delta))

    @_refusing
    def grip(self, width: float) -> Outcome:
        """Open each finger to ``width`` m (0 closes)."""
        reach.grip(self.bench, self.arm, width)
        return Outcome(f"fingers at {self.controller.gripper() * 1000:.1f} mm each")

    @_refusing
    def keyframe(self) -> Outcome:
        """Set a keyframe here, relative to the skill's default object."""
        return self._keyframe_set(self.trainer.set_keyframe())

    @_refusing
    def keyframe_relative_to(self, reference: str | None) -> Outcome:
        """Set a keyframe here, relative to ``reference`` (``None``: joints and fingers only)."""
        return self._keyframe_set(self.trainer.set_keyframe(reference))

    @_refusing
    def undo(self) -> Outcome:
        """Remove the last keyframe."""
        self.trainer.undo()
        return Outcome(f"{len(self.trainer.keyframes)} keyframe(s) left")

    @_refusing
    def finish(self) -> Outcome:
        """Save the skill (its last keyframe is the goal); a failed save keeps the
        demonstration, to finish again once fixed."""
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

    @_refusing
    def cancel(self) -> Outcome:
        """Drop the demonstration; nothing is saved."""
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

    def _went(self, q: jogging.FloatArray) -> Outcome:
        jogging.go_to(self.bench, self.arm, q)
        return Outcome(self.describe(brief=True))

    def _keyframe_set(self, state: SkillState) -> Outcome:
        return Outcome(f"keyframe {len(self.trainer.keyframes)} set ({state.id[:8]})")

    # -- text commands -------------------------------------------------------------------------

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
        return _refusing(handler)(args)

    def _commands(self) -> dict[str, Callable[[list[str]], Outcome]]:
        return {
            "joint": self._joint_command,
            "joints": lambda args: self.go_to(self._numbers(args, 5, "joints Q1 Q2 Q3 Q4 Q5")),
            "move": self._move_command,
            "nudge": self._nudge_command,
            "grip": lambda args: self.grip(self._numbers(args, 1, "grip WIDTH")[0]),
            "key": self._key_command,
            "undo": lambda args: self.undo(),
            "show": lambda args: Outcome(self.describe()),
            "finish": lambda args: self.finish(),
            "cancel": lambda args: self.cancel(),
            "help": lambda args: Outcome(HELP),
        }

    @staticmethod
    def _numbers(args: list[str], count: int, usage: str) -> list[float]:
        if len(args) != count:
            raise CommandError(f"usage: {usage}")
        try:
            values = [float(a) for a in args]
        except ValueError:
            raise CommandError(f"usage: {usage} (numbers expected, got {args})") from None
        if not all(np.isfinite(values)):
            raise CommandError(f"usage: {usage} (finite numbers expected)")
        return values

    def _joint_command(self, args: list[str]) -> Outcome:
        if len(args) != 2 or not args[0].isdigit() or not 1 <= int(args[0]) <= 5:
            raise CommandError("usage: joint K DELTA  (K from 1 to 5)")
        delta = self._numbers(args[1:], 1, "joint K DELTA")[0]
        return self.jog_joint(int(args[0]), delta)

    def _move_command(self, args: list[str]) -> Outcome:
        point = self._numbers(args[:3], 3, "move X Y Z [x|y]")
        return self.move_to(point, self._across(args, "move X Y Z [x|y]"))

    def _nudge_command(self, args: list[str]) -> Outcome:
        delta = self._numbers(args[:3], 3, "nudge DX DY DZ [x|y]")
        return self.nudge(delta, self._across(args, "nudge DX DY DZ [x|y]"))

    @staticmethod
    def _across(args: list[str], usage: str) -> str | None:
        if len(args) > 4:
            raise CommandError(f"usage: {usage}")
        return args[3].lower() if len(args) == 4 else None

    def _key_command(self, args: list[str]) -> Outcome:
        if len(args) > 1:
            raise CommandError("usage: key [OBJECT|none]")
        if not args:
            return self.keyframe()
        reference = None if args[0].lower() == "none" else args[0]
        if reference is not None and reference not in layout.BLOCK_NAMES:
            raise CommandError(
                f"no object {reference!r}; the objects are {layout.BLOCK_NAMES} (or none)"
            )
        return self.keyframe_relative_to(reference)
