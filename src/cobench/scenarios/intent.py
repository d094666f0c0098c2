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

from cobench.planning import ForceFn, other_agents_force
from cobench.planning.intent import (
    IntentBelief,
    IntentParams,
    brier_score,
    goal_evidence,
    update_belief,
)
from cobench.runtime.executive import zero_force
from cobench.scenarios.robot import CUE_PERIOD, ROBOT
from cobench.tasks import Status, snapshot_node

if TYPE_CHECKING:
    from cobench.scenarios.episode import Episode

CALIBRATION_BINS = 10
"""Equal-width probability bins of the reliability table."""


class IntentInput:
    """The robot's input under the intent policy: ``(zero_force, told)`` with ``told`` =
    each undone skill node -> P(the person heads for its role)."""

    def __init__(self, episode: Episode, params: IntentParams | None = None) -> None:
        self._episode = episode
        self.params = IntentParams() if params is None else params
        self.beliefs: list[tuple[float, IntentBelief]] = []
        """Every belief, with its time: what the measurement scores."""
        self.truths: list[str] = []
        """The person's true goal when each belief was formed, written by the scenario's
        measurement (never read here: the robot does not see it)."""
        self._belief: IntentBelief | None = None
        self._at: float | None = None
        self._told: Mapping[str, float] = {}
        self._sample: tuple[float, np.ndarray] | None = None
        self._velocity = np.zeros(2)

    def __call__(self, t: float) -> tuple[ForceFn, Mapping[str, float] | None]:
        if self._at is None or t - self._at >= CUE_PERIOD - 1e-9:
            self._update(t)
        return zero_force, self._told

    def _update(self, t: float) -> None:
        episode = self._episode
        sample = episode.last_sample
        dt = 0.0 if self._at is None else t - self._at
        self._at = t
        roles = self._undone_by_role()
        goals = self._goals(roles)
        if sample is None or not goals:
            return
        self._track(sample)
        force = other_agents_force(episode.field, ROBOT, now=t)
        hand = sample[1][:2]
        evidence = {
            role: goal_evidence(hand, self._velocity, points, float(np.max(force(points))))
            for role, points in goals.items()
        }
        belief = self._belief or IntentBelief.uniform(list(goals))
        self._belief = update_belief(belief, evidence, dt, self.params)
        self.beliefs.append((t, self._belief))
        self._told = {
            node: self._belief.of(role) for role, members in roles.items() for node in members
        }

    def _track(self, sample: tuple[float, np.ndarray]) -> None:
        """The hand's velocity in the table plane from the last two samples delivered."""
        previous = self._sample
        if previous is not None and sample[0] > previous[0]:
            self._velocity = (sample[1][:2] - previous[1][:2]) / (sample[0] - previous[0])
        self._sample = sample

    def _undone_by_role(self) -> dict[str, list[str]]:
        """The roles the robot could still take -> their skill nodes not done yet."""
        episode = self._episode
        snapshot = episode.snapshot()
        roles: dict[str, list[str]] = {}
        for node, plan in episode.plans.items():
            if Status(snapshot_node(snapshot, node)["status"]) is Status.DONE:
                continue
            if snapshot_node(snapshot, plan.role).get("owner") not in (None, ROBOT):
                continue  # the person's own claimed role is no goal to infer: it is taken
            roles.setdefault(plan.role, []).append(node)
        return roles

    def _goals(self, roles: Mapping[str, Sequence[str]]) -> dict[str, np.ndarray]:
        """Each of ``roles`` (role -> its undone skill nodes) -> where those skills work
        (K, 2); a role none of whose skills has a place is left out."""
        regions = self._episode.regions
        goals = {}
        for role, nodes in roles.items():
            points = [p for p in (regions(node)[:, :2] for node in nodes) if len(p)]
            if points:
                goals[role] = np.concatenate(points)
        return goals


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


__all__ = ["IntentInput", "score_beliefs"]
