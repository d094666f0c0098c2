"""The intent policy's input: the robot's belief about which role the person heads for,
worked out from what the robot perceives (the hand samples its sensor delivered, the
person's social force, the task tree and where each skill works), told to the planner as the
force on each role's steps.

:class:`IntentInput` never reads the simulated person. The scenario's measurement scores its
beliefs against the person's true role afterwards (:func:`score_beliefs`), which is how the
filter's calibration is measured.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from cobench.planning import ForceFn, Mode, other_agents_force, read_task_view
from cobench.planning.intent import (
    IntentBelief,
    IntentParams,
    IntentTracker,
    brier_score,
    ready_next_steps,
)
from cobench.runtime.executive import zero_force
from cobench.scenarios.robot import CUE_PERIOD, ROBOT, places_of
from cobench.tasks import Status, snapshot_node

if TYPE_CHECKING:
    from cobench.scenarios.episode import Episode

CALIBRATION_BINS = 10
"""Equal-width probability bins of the reliability table."""


ACT_PROBABILITY = 0.6
"""Student mode: the belief at which the robot takes a role's next step as meant. Below it the
step is told no force at all, so the student waits for guidance; at it and above, P itself
(above the planner's ``min_force``), so the student starts it."""


class IntentInput:
    """The robot's input under the intent policy: ``(zero_force, told)``.

    - peer: the goals are the roles the robot could still take, each with the places of its
      undone skills; ``told`` = each undone skill node -> P(the person heads for its role);
    - student: the goals are the steps that could start now (each role's next one, its
      preconditions done), each with its places (where an instructor would point); ``told`` =
      each such step -> P(the instructor means it) once P is at least
      :data:`ACT_PROBABILITY`, else 0. A step is its own hypothesis, so the belief a role's
      last step earned does not pass to the role's next one.
    """

    def __init__(self, episode: Episode, params: IntentParams | None = None) -> None:
        self._episode = episode
        self._student = episode.config.mode is Mode.STUDENT
        self.tracker = IntentTracker(params, period=CUE_PERIOD)
        """The filter over the hand's history (its latest belief is ``tracker.belief``)."""
        self.beliefs: list[tuple[float, IntentBelief]] = []
        """Every belief, with its time: what the measurement scores."""
        self.truths: list[str] = []
        """The person's true goal when each belief was formed, written by the scenario's
        measurement (never read here: the robot does not see it)."""
        self._told: Mapping[str, float] = {}

    @property
    def params(self) -> IntentParams:
        """The filter's model."""
        return self.tracker.params

    def __call__(self, t: float) -> tuple[ForceFn, Mapping[str, float] | None]:
        if self.tracker.due(t):
            self._update(t)
        return zero_force, self._told

    def _update(self, t: float) -> None:
        episode = self._episode
        goals = self._goal_nodes()
        force = other_agents_force(episode.field, ROBOT, now=t)
        belief = self.tracker.update(t, episode.last_sample, self._goals(goals), force)
        if belief is None:
            return
        self.beliefs.append((t, belief))
        told = _acting if self._student else float
        self._told = {
            node: told(belief.of(goal)) for goal, members in goals.items() for node in members
        }

    def _goal_nodes(self) -> dict[str, list[str]]:
        """Each goal -> the skill nodes told its probability: the roles the robot could still
        take -> their skill nodes not done yet (peer); the steps that could start now -> that
        step (student)."""
        episode = self._episode
        snapshot = episode.snapshot()
        if self._student:
            return _ready_next_steps(snapshot)
        roles: dict[str, list[str]] = {}
        for node, plan in episode.plans.items():
            if Status(snapshot_node(snapshot, node)["status"]) is Status.DONE:
                continue
            if snapshot_node(snapshot, plan.role).get("owner") not in (None, ROBOT):
                continue  # the person's own claimed role is no goal to infer: it is taken
            roles.setdefault(plan.role, []).append(node)
        return roles

    def _goals(self, goals: Mapping[str, Sequence[str]]) -> dict[str, np.ndarray]:
        """Each of ``goals`` (goal -> its skill nodes) -> where those skills work (K, 2); a
        goal none of whose skills has a place is left out."""
        regions = self._episode.regions
        found = {goal: places_of(regions, nodes) for goal, nodes in goals.items()}
        return {goal: points for goal, points in found.items() if points is not None}


def _acting(p: float) -> float:
    return p if p >= ACT_PROBABILITY else 0.0


def _ready_next_steps(snapshot: Mapping[str, Any]) -> dict[str, list[str]]:
    """Each step an instructor could mean now (``ready_next_steps``) -> [that step]."""
    return {step: [step] for step in ready_next_steps(read_task_view(snapshot), ROBOT)}


def score_beliefs(beliefs: Sequence[tuple[IntentBelief, str]]) -> dict[str, Any]:
    """The calibration of ``beliefs`` against the truth each was held under: the mean Brier
    score, and per probability bin the mean predicted probability and how often it was true
    (every hypothesis of every belief counts once; a reliability diagram's points)."""
    if not beliefs:
        return {"brier": None, "bins": []}
    scores = [brier_score(belief, truth) for belief, truth in beliefs]
    counts = np.zeros(CALIBRATION_BINS)
    predicted = np.zeros(CALIBRATION_BINS)
    hits = np.zeros(CALIBRATION_BINS)
    for belief, truth in beliefs:
        for name, p in belief.probabilities.items():
            k = min(CALIBRATION_BINS - 1, int(p * CALIBRATION_BINS))
            counts[k] += 1
            predicted[k] += p
            hits[k] += 1.0 if name == truth else 0.0
    bins = [
        {
            "low": k / CALIBRATION_BINS,
            "high": (k + 1) / CALIBRATION_BINS,
            "count": int(counts[k]),
            "predicted": float(predicted[k] / counts[k]),
            "observed": float(hits[k] / counts[k]),
        }
        for k in range(CALIBRATION_BINS)
        if counts[k]
    ]
    return {"brier": float(np.mean(scores)) if scores else None, "bins": bins}


__all__ = ["ACT_PROBABILITY", "IntentInput", "score_beliefs"]
