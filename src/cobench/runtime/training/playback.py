"""Trying a skill on the training bench: ``/skills/play`` and ``/skills/stage``.

A play runs on the service's worker thread until the skill ends, is stopped
(``/skills/stop``) or runs past its timeout, publishing the bench's state as it goes, as
``tools/teach_construction_skills.py`` plays skills. It may be paced to a simulated speed (by
the runtime's :class:`~cobench.runtime.pacing.Pacer`, which a stop cuts short).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from cobench.runtime.pacing import Pacer
from cobench.runtime.training.bench import TrainingBench
from cobench.runtime.training.catalog import SkillCatalog
from cobench.runtime.training.messages import RequestError, arm_name, check_fields
from cobench.runtime.training.names import PLAY, STAGE
from cobench.scene import layout
from cobench.sim.skill_world import BenchWorld, world_solver
from cobench.skills.executor import SkillExecutor, staged_demonstration
from cobench.skills.features import feature_arm, retarget
from cobench.skills.model import Skill

__all__ = ["PUBLISH_PERIOD", "Pacing", "SkillPlayer"]

PUBLISH_PERIOD = 0.05
"""Wall seconds between ``/training/state`` messages while a skill plays."""


@dataclass(frozen=True, slots=True)
class Pacing:
    """How a play runs.

    Args:
        speed: simulated seconds per wall second (``None``: as fast as the simulator goes).
        timeout: simulated seconds a play may last before it is aborted.
    """

    speed: float | None = None
    timeout: float = 60.0

    def __post_init__(self) -> None:
        speed, timeout = self.speed, self.timeout
        if speed is not None and not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be > 0 simulated s per wall s, or None; got {speed!r}")
        if not (math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"timeout must be > 0 simulated seconds, got {timeout!r}")


class SkillPlayer:
    """Plays the skills of ``catalog`` on ``bench``.

    Args:
        bench: the training bench.
        catalog: where skills are looked up.
        pacing: the play's speed and timeout.
        abort: set when the play under way should stop.
    """

    def __init__(
        self,
        bench: TrainingBench,
        catalog: SkillCatalog,
        pacing: Pacing,
        abort: threading.Event,
    ) -> None:
        self.bench = bench
        self.catalog = catalog
        self.pacing = pacing
        self._abort = abort

    def play(self, request: dict[str, Any]) -> dict[str, Any]:
        """``/skills/play``: play the skill's path."""
        check_fields(PLAY, request, ("name",), ("arm",))
        skill, arm = self._playable(request)
        return self._run(skill, arm, None)

    def stage(self, request: dict[str, Any]) -> dict[str, Any]:
        """``/skills/stage``: play the instructor's staged demonstration of the skill."""
        check_fields(STAGE, request, ("name", "repetitions"), ("arm",))
        m = request["repetitions"]
        if isinstance(m, bool) or not isinstance(m, int) or m < 0:
            raise RequestError(f"repetitions must be an integer >= 0, got {m!r}")
        skill, arm = self._playable(request)
        return {"repetitions": m, **self._run(skill, arm, staged_demonstration(skill, m))}

    def _playable(self, request: Mapping[str, Any]) -> tuple[Skill, str]:
        self.bench.idle("play a skill")
        skill, _, _ = self.catalog.find(request["name"])
        if "arm" in request:
            arm = arm_name(request["arm"])
        else:
            taught = feature_arm(skill.features)
            if taught is None:
                raise RequestError(
                    f"skill {skill.name!r} names no arm in its features: give arm, one of "
                    f"{list(layout.ARM_NAMES)}"
                )
            arm = taught
        return skill, arm

    def _run(self, skill: Skill, arm: str, keyframes: Sequence[str] | None) -> dict[str, Any]:
        """Play ``keyframes`` of ``skill`` (its path by default) on ``arm`` until it ends,
        publishing the state as it goes; the reply."""
        workbench = self.bench.workbench
        played = retarget(skill, arm)
        executor = SkillExecutor(
            workbench.arm(arm),
            arm=arm,
            world=BenchWorld(workbench),
            solve=world_solver(workbench, arm),
        )
        executor.start(played, workbench.time, keyframes)  # SkillError: nothing moved
        self.bench.arm, self.bench.playing = arm, skill.name
        pacer = Pacer(self.pacing.speed or 0.0, self._abort)
        try:
            self.bench.changed()
            deadline = workbench.time + self.pacing.timeout
            pacer.wait_for(workbench.time)  # the origin: the play's start
            published = time.monotonic()
            while executor.active and workbench.time < deadline:
                if self._abort.is_set():
                    executor.abort(workbench.time)
                    break
                workbench.step(0.01)
                executor.update(workbench.time)
                pacer.wait_for(workbench.time)
                if time.monotonic() - published >= PUBLISH_PERIOD:
                    published = time.monotonic()
                    self.bench.changed()
            if executor.active:
                executor.abort(workbench.time)
        finally:
            self.bench.playing = None
        state = self.bench.changed()
        result = executor.state.value
        return {
            "ok": result == "done",
            "error": "" if result == "done" else f"{skill.name} {result}: {executor.reason}",
            "name": skill.name,
            "arm": arm,
            "execution": result,
            "reason": executor.reason,
            "events": [asdict(event) for event in executor.events],
            "keyframes": list(executor.sequence),
            "visited": list(executor.visited),
            "state": state,
        }
