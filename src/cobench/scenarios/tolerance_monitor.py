"""The robot's encounters with one person through an episode, for learning their tolerance
(:mod:`cobench.planning.tolerance`, ``docs/tolerance.md``).

:class:`ToleranceMonitor` reads only what the robot perceives: the task tree (which role it
holds), the person's social force on that role (from the hand samples its sensor delivered,
at the places its skills work), and its own separation monitor's stops. It never reads the
simulated person.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from cobench.planning import other_agents_force
from cobench.planning.tolerance import (
    Encounter,
    Outcome,
    Reading,
    ToleranceParams,
    follow_encounter,
)
from cobench.scenarios.robot import CUE_PERIOD, ROBOT, places_of
from cobench.tasks import Status, snapshot_node

if TYPE_CHECKING:
    from cobench.scenarios.episode import Episode


class ToleranceMonitor:
    """Follows the robot's encounters with the person through one episode; call it after
    every tick (it reads every ``CUE_PERIOD``). ``outcomes`` are the encounters that ended,
    with their times."""

    def __init__(self, episode: Episode, params: ToleranceParams | None = None) -> None:
        self._episode = episode
        self.params = ToleranceParams() if params is None else params
        self.outcomes: list[tuple[float, Outcome]] = []
        self._encounter: Encounter | None = None
        self._at: float | None = None
        self._seen = 0
        self._stopped: set[str] = set()
        self._held: str | None = None

    def __call__(self, going: bool = True) -> None:
        episode = self._episode
        t = float(episode.bench.time)
        self._watch_stops()
        if self._at is not None and t - self._at < CUE_PERIOD - 1e-9:
            return
        self._at = t
        snapshot = episode.snapshot()
        if self._encounter is not None and _done(snapshot, self._encounter.role):
            self._encounter = None  # the robot finished that role: it tells nothing
        held = _held_role(snapshot)
        force = None if held is None else self._force_on(held, snapshot, t)
        if force is None:
            held = None  # none, or a role none of whose undone skills has a place
        previous, self._held = self._held, held
        left = None
        if previous is not None and previous != held and not _done(snapshot, previous):
            left = self._force_on(previous, snapshot, t)
        reading = Reading(t, held, force, bool(self._stopped), left)
        self._encounter, outcome = follow_encounter(self._encounter, reading, self.params)
        if outcome is not None:
            self.outcomes.append((t, outcome))

    def finish(self) -> None:
        """End an encounter still under way when the episode ends: the person neither came
        in nor made the robot give way, so it counts as a yield."""
        encounter = self._encounter
        finished = encounter is not None and _done(self._episode.snapshot(), encounter.role)
        if encounter is not None and not encounter.counted and not finished:
            self.outcomes.append((float(self._episode.bench.time), Outcome.YIELD))
        self._encounter = None

    def _watch_stops(self) -> None:
        """The robot's own monitor's stops and resumes since the last call."""
        events = self._episode.events
        for event in events[self._seen :]:
            if event.get("agent") != ROBOT:
                continue
            if event["type"] == "protective_stop":
                self._stopped.add(str(event.get("arm")))
            elif event["type"] == "protective_resume":
                self._stopped.discard(str(event.get("arm")))
        self._seen = len(events)

    def _force_on(self, role: str, snapshot: Mapping[str, Any], t: float) -> float | None:
        """The person's force on ``role``'s undone skills (the largest over where they
        work); None when none of them has a place."""
        episode = self._episode
        nodes = (n for n, plan in episode.plans.items() if plan.role == role)
        points = places_of(episode.regions, (n for n in nodes if not _done(snapshot, n)))
        if points is None:
            return None
        force = other_agents_force(episode.field, ROBOT, now=t)
        values = np.asarray(force(points), dtype=np.float64)
        return float(np.clip(values.max(), 0.0, 1.0))


def _done(snapshot: Mapping[str, Any], node: str) -> bool:
    return Status(snapshot_node(snapshot, node)["status"]) is Status.DONE


def _held_role(snapshot: Mapping[str, Any]) -> str | None:
    """The role the robot owns and has not finished, if any."""
    for role in snapshot["root"].get("children") or []:
        if role.get("owner") == ROBOT and role.get("status") != Status.DONE.value:
            return str(role["id"])
    return None


__all__ = ["ToleranceMonitor"]
