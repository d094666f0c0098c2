"""The ``roles`` scenario: one person who changes role mid-task (they learn a step, teach
one, then work alongside), and whether the robot's mode follows them (``docs/roles.md``).

The robot starts as a student. Under the paper's planner its mode stays fixed; under the
``roles`` policy it infers the person's role and switches (:mod:`cobench.planning.roles`).
:func:`following` measures, per phase of the person, whether the robot was in the mode that
answers it, and how long after the phase began it got there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from cobench.planning import Mode
from cobench.scenarios.hooks import ScenarioHooks
from cobench.scenarios.people import HUMAN, Human
from cobench.scenarios.people.changer import RoleChanger
from cobench.scenarios.robot import ROBOT, planner_mode

if TYPE_CHECKING:
    from cobench.scenarios.episode import Episode

ANSWERS: Mapping[str, Mode] = {
    "learn": Mode.INSTRUCTOR,
    "teach": Mode.STUDENT,
    "work": Mode.PEER,
    "prompt": Mode.STUDENT,
    "finish": Mode.STUDENT,
}
"""The robot's mode that answers each phase of the person."""


class RolesScenario(ScenarioHooks):
    """The person who changes role (:class:`RoleChanger`); done when the structure stands and
    the task tree is done."""

    def initialize_episode(self, episode: Episode) -> Human:
        return RoleChanger(episode.traits, episode.person_rng)

    def person(self, episode: Episode) -> dict[str, Any]:
        person = episode.human
        return {"patience": person.patience} if isinstance(person, RoleChanger) else {}

    def roles(self, episode: Episode) -> dict[str, Any]:
        summary = super().roles(episode)
        events = sorted(episode.events, key=lambda e: e["t"])
        end = float(episode.bench.time)
        return {**summary, **following(events, planner_mode(episode.config), end)}


def following(events: Sequence[Mapping[str, Any]], start: Mode, end: float) -> dict[str, Any]:
    """Per phase of the person (their ``phase`` reports, each lasting to the next), the mode
    it wanted, whether the robot was in it at some moment of the phase, and after how many
    seconds (0: it already was; the robot's mode starts as ``start`` and changes with its
    ``mode`` events). ``phases_followed`` counts the phases learn, teach and work that the
    robot followed in any of their stretches (a phase resumed after a prompt is the same
    phase); the fallbacks ``prompt`` and ``finish`` are listed but not counted."""
    changes = [(float(e["t"]), Mode(e["mode"])) for e in events if _is(e, ROBOT, "mode")]
    starts = [(float(e["t"]), e) for e in events if _is(e, HUMAN, "phase")]
    phases: list[dict[str, Any]] = []
    for k, (t0, report) in enumerate(starts):
        t1 = starts[k + 1][0] if k + 1 < len(starts) else end
        phase = str(report["phase"])
        wanted = ANSWERS[phase]
        mode = start
        for t, changed in changes:
            if t <= t0:
                mode = changed
        latency: float | None = 0.0 if mode is wanted else None
        if latency is None:
            latency = next((t - t0 for t, m in changes if t0 < t < t1 and m is wanted), None)
        phases.append(
            {
                "phase": phase,
                "resumed": bool(report.get("resumed", False)),
                "start": round(t0, 4),
                "end": round(t1, 4),
                "wanted": wanted.value,
                "followed": latency is not None,
                "latency": None if latency is None else round(latency, 4),
            }
        )
    counted = {p["phase"] for p in phases} - {"prompt", "finish"}
    followed = {p["phase"] for p in phases if p["followed"]} & counted
    first = [p for p in phases if p["phase"] in counted and not p["resumed"]]
    switched = [float(p["latency"]) for p in first if p["latency"]]
    return {
        "phases": phases,
        "phases_followed": len(followed),
        "phases_counted": len(counted),
        "mean_switch_latency": round(sum(switched) / len(switched), 4) if switched else None,
    }


def _is(event: Mapping[str, Any], agent: str, kind: str) -> bool:
    return event.get("agent") == agent and event.get("type") == kind


__all__ = ["ANSWERS", "RolesScenario", "following"]
