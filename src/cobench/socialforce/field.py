"""Social force of many agents, keyed by agent id (docs/design.md §2, "Several agents")."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Literal, get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.socialforce.ellipse import Ellipse, as_points, zero_force
from cobench.socialforce.estimator import SocialForceEstimator
from cobench.socialforce.params import SocialForceParams

FloatArray = NDArray[np.float64]

Combine = Literal["max", "sum"]
"""How the forces of several agents at one point combine: the strongest (``"max"``, default)
or their sum clipped to [0, 1] (``"sum"``), so a combined force is always in [0, 1]."""


class SocialForceField:
    """One estimator per agent; the planner asks for the force of agents other than itself.

    With ``now=None`` each agent's window ends at its own newest sample, so an agent that
    stopped sending keeps its last ellipse; a real-time caller passes the current time as
    ``now``, and an agent silent for longer than the window then exerts no force.
    """

    def __init__(self, params: SocialForceParams = SocialForceParams(), dims: int = 2) -> None:
        SocialForceEstimator(params, dims)  # validates dims before anything is stored
        self.params = params
        self.dims = dims
        self._estimators: dict[str, SocialForceEstimator] = {}

    @property
    def agents(self) -> tuple[str, ...]:
        """Ids of every agent that has sent a sample, in order of first appearance."""
        return tuple(self._estimators)

    def estimator(self, agent: str) -> SocialForceEstimator:
        """The estimator of ``agent`` (``KeyError`` if it never sent a sample)."""
        return self._estimators[agent]

    def add(self, agent: str, t: float, position: ArrayLike) -> None:
        """Record one sample of ``agent``; bad input raises ``ValueError`` and changes nothing."""
        estimator = self._estimator_for(agent)
        estimator.add(t, position)
        self._estimators.setdefault(agent, estimator)

    def extend(self, agent: str, times: ArrayLike, positions: ArrayLike) -> None:
        """Record several samples of ``agent`` at once (all or none)."""
        estimator = self._estimator_for(agent)
        estimator.extend(times, positions)
        self._estimators.setdefault(agent, estimator)

    def _estimator_for(self, agent: str) -> SocialForceEstimator:
        """The agent's estimator, or a new one that is kept only once a sample is accepted."""
        if not isinstance(agent, str) or not agent:
            raise ValueError(f"agent id must be a non-empty string, got {agent!r}")
        existing = self._estimators.get(agent)
        return existing if existing is not None else SocialForceEstimator(self.params, self.dims)

    def remove(self, agent: str) -> None:
        """Forget ``agent`` entirely (it left the team)."""
        self._estimators.pop(agent, None)

    def ellipses(self, now: float | None = None, exclude: Iterable[str] = ()) -> dict[str, Ellipse]:
        """Each agent's current ellipse; agents without one (too few samples) are left out."""
        skip = _agent_set(exclude)
        found = {}
        for agent, estimator in self._estimators.items():
            if agent in skip:
                continue
            ellipse = estimator.ellipse(now)
            if ellipse is not None:
                found[agent] = ellipse
        return found

    def values(
        self, points: ArrayLike, now: float | None = None, exclude: Iterable[str] = ()
    ) -> dict[str, FloatArray]:
        """The parts of ``value``: each agent's force at ``points`` (agents with an ellipse)."""
        array = as_points(points, self.dims)
        return {agent: e.value(array) for agent, e in self.ellipses(now, exclude).items()}

    def value(
        self,
        points: ArrayLike,
        now: float | None = None,
        exclude: Iterable[str] = (),
        combine: Combine = "max",
    ) -> FloatArray:
        """Combined force of every agent not in ``exclude`` at ``points`` → (N,) in [0, 1]."""
        if combine not in get_args(Combine):
            raise ValueError(f"combine must be one of {get_args(Combine)}, got {combine!r}")
        array = as_points(points, self.dims)
        parts = self.values(array, now, exclude)
        if not parts:
            return zero_force(array, self.dims)
        return combine_values(parts, array.shape[0], combine)


def combine_values(parts: Mapping[str, FloatArray], n: int, combine: Combine = "max") -> FloatArray:
    """Combine per-agent forces over ``n`` points: max, or sum clipped to [0, 1]."""
    total = np.zeros(n)
    for part in parts.values():
        if combine == "max":
            np.maximum(total, part, out=total)
        else:
            total += part
    if combine == "sum":
        np.clip(total, 0.0, 1.0, out=total)
    return total


def _agent_set(agents: Iterable[str]) -> frozenset[str]:
    if isinstance(agents, str):
        return frozenset((agents,))
    return frozenset(agents)
