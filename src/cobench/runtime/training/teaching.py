"""Kinesthetic teaching over the bus: the ``/training/*`` requests that record a demonstration
on the training bench, each carried out by the bench's ``TrainingSession`` (the same actions
``cobench train`` takes from text commands). They run on the service's worker thread.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from cobench.robot.youbot import YOUBOT_ARM
from cobench.runtime.training.bench import TrainingBench
from cobench.runtime.training.feature_choice import chosen_features, chosen_reference
from cobench.runtime.training.messages import (
    RequestError,
    arm_name,
    check_fields,
    number,
    numbers,
)
from cobench.runtime.training.names import CANCEL, JOG, KEYFRAME, RESET, SAVE, START, UNDO, USAGE
from cobench.runtime.training.session import TrainingSession
from cobench.scene import layout
from cobench.skills.features import feature_arm
from cobench.skills.library import SkillLibrary, check_skill_name, skill_to_dict

__all__ = ["Teaching"]


class Teaching:
    """The teaching services' work on ``bench``, saving into ``library``."""

    def __init__(self, bench: TrainingBench, library: SkillLibrary) -> None:
        self.bench = bench
        self.library = library

    def start(self, request: dict[str, Any]) -> dict[str, Any]:
        """``/training/start``: begin a demonstration of a new skill, or one to merge."""
        check_fields(START, request, ("name", "arm"), ("features", "reference"))
        self.bench.idle("start a demonstration")
        name = check_skill_name(request["name"])
        arm = arm_name(request["arm"])
        existing = self.library.load(name) if name in self.library else None
        if existing is not None:
            taught_on = feature_arm(existing.features)
            if taught_on is not None and taught_on != arm:
                raise RequestError(
                    f"skill {name!r} is already in the library and drives {taught_on}: teach it "
                    "on that arm to add a demonstration, or choose another name"
                )
        features = chosen_features(request, arm, existing)
        reference = chosen_reference(request, features, existing)
        session = TrainingSession(
            self.bench.workbench, arm, name, self.library, reference=reference, features=features
        )
        self.bench.session, self.bench.arm = session, arm
        return {
            "name": name,
            "arm": arm,
            "features": list(features),
            "reference": reference,
            "merging": session.merging,
            "state": self.bench.changed(),
        }

    def jog(self, request: dict[str, Any]) -> dict[str, Any]:
        """``/training/jog``: move the arm one of the ways ``USAGE[JOG]`` lists."""
        session = self.bench.recording("jog the arm")
        modes = [key for key in ("joint", "joints", "cartesian", "gripper") if key in request]
        if len(modes) != 1:
            raise RequestError(f"give exactly one way to move; expected {USAGE[JOG]}")
        mode = modes[0]
        if mode == "joint":
            self._jog_joint(session, request)
        elif mode == "joints":
            check_fields(JOG, request, ("joints",))
            session.go_to(numbers(request["joints"], YOUBOT_ARM.dof, "joints"))
        elif mode == "cartesian":
            check_fields(JOG, request, ("cartesian",), ("across",))
            self._jog_cartesian(session, request)
        else:
            check_fields(JOG, request, ("gripper",))
            session.grip(number(request["gripper"], "gripper"))
        state = self.bench.changed()
        return {
            "joints": state["joints"],
            "gripper": state["gripper"],
            "tcp": state["tcp"],
            "state": state,
        }

    @staticmethod
    def _jog_joint(session: TrainingSession, request: Mapping[str, Any]) -> None:
        check_fields(JOG, request, ("joint",), ("delta", "value"))
        k = request["joint"]
        if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= YOUBOT_ARM.dof:
            raise RequestError(f"joint must be an integer from 1 to {YOUBOT_ARM.dof}, got {k!r}")
        if ("delta" in request) == ("value" in request):
            raise RequestError(f"give either delta or value for joint {k}; expected {USAGE[JOG]}")
        if "delta" in request:
            session.jog_joint(k, number(request["delta"], "delta"))
        else:
            session.set_joint(k, number(request["value"], "value"))

    @staticmethod
    def _jog_cartesian(session: TrainingSession, request: Mapping[str, Any]) -> None:
        """Move the TCP by ``cartesian`` (world, m): without ``across`` keeping the gripper's
        orientation where it can (``TrainingSession.step``), else approaching from above
        with the fingers closing along ``across`` (``TrainingSession.nudge``)."""
        delta = numbers(request["cartesian"], 3, "cartesian")
        across = request.get("across")
        if across is None:
            session.step(delta)
        elif across in ("x", "y"):
            session.nudge(delta, across)
        else:
            raise RequestError(f'across must be "x" or "y" (or left out), got {across!r}')

    def keyframe(self, request: dict[str, Any]) -> dict[str, Any]:
        """``/training/keyframe``: record the arm's pose, relative to ``reference`` if given."""
        check_fields(KEYFRAME, request, (), ("reference",))
        session = self.bench.recording("set a keyframe")
        if "reference" not in request:
            session.keyframe()
        else:
            reference = request["reference"]
            if reference is not None and reference not in layout.BLOCK_NAMES:
                raise RequestError(
                    f"reference must be null or one of {list(layout.BLOCK_NAMES)}, got "
                    f"{reference!r}"
                )
            session.keyframe_relative_to(reference)
        keyframe = session.trainer.keyframes[-1]
        state = self.bench.changed()
        return {
            "keyframes": state["keyframes"],
            "keyframe": {
                "id": keyframe.id,
                "values": dict(keyframe.values),
                "end_effector": (
                    None if keyframe.end_effector is None else list(keyframe.end_effector)
                ),
                "reference": keyframe.extras.get("reference"),
            },
            "state": state,
        }

    def undo(self, request: dict[str, Any]) -> dict[str, Any]:
        """``/training/undo``: drop the last keyframe."""
        check_fields(UNDO, request, ())
        self.bench.recording("undo a keyframe").undo()
        state = self.bench.changed()
        return {"keyframes": state["keyframes"], "state": state}

    def save(self, request: dict[str, Any]) -> dict[str, Any]:
        """``/training/save``: save the demonstration into the library (merging if it was)."""
        check_fields(SAVE, request, (), ("name",))
        session = self.bench.recording("save")
        if "name" in request and request["name"] != session.name:
            raise RequestError(
                f"the demonstration was started as {session.name!r}, not "
                f"{request['name']!r}; cancel and start again to use another name"
            )
        outcome = session.finish()
        skill = outcome.skill
        assert skill is not None
        self.bench.session = None
        state = self.bench.changed()
        return {
            "name": skill.name,
            "file": str(self.library.path(skill.name)),
            "merged": session.merging,
            "message": outcome.message,
            "path": list(skill.path()),
            "skill": skill_to_dict(skill),
            "state": state,
        }

    def cancel(self, request: dict[str, Any]) -> dict[str, Any]:
        """``/training/cancel``: drop the demonstration."""
        check_fields(CANCEL, request, ())
        session = self.bench.recording("cancel")
        session.cancel()
        self.bench.session = None
        return {"cancelled": session.name, "state": self.bench.changed()}

    def reset(self, request: dict[str, Any]) -> dict[str, Any]:
        """``/training/reset``: put the bench back to its start layout."""
        check_fields(RESET, request, ())
        self.bench.idle("reset the bench")
        self.bench.reset()
        return {"state": self.bench.changed()}
