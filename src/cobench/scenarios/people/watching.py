"""How a person reads the robot from its visible motion: which arm is moving, where it is
heading, how long the arms have been still.

Everything here is built from successive :class:`~cobench.scenarios.people.view.PersonView`
instances, never from the robot's intent: an arm "heads for" a place when it moves with its
gripper end close to the place or closing in on it over the last moments. A person who
*projects* the arm's motion reads it by its social force instead: the paper's ellipse of its
gripper end, built from the last moments of its seen motion exactly as the robot builds the
person's (:meth:`ArmWatch.projected`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Collection, Mapping

import numpy as np
from numpy.typing import NDArray

from cobench.scenarios.people.view import PersonView
from cobench.socialforce import SocialForceEstimator, SocialForceParams

FloatArray = NDArray[np.float64]

MOVING_SPEED = 0.03
"""An arm whose fastest link is faster than this (m/s) is seen to move."""

NEAR = 0.10
"""A gripper end this close (m, table plane) to a place is at it."""

CLOSING = 0.04
"""A gripper end that came this much closer (m) to a place within ``MEMORY`` heads for it."""

MEMORY = 1.0
"""Seconds of each arm's motion a person keeps in mind."""

TOUCHING = 0.12
"""An arm with a link this close (m, table plane) to the person's own hand may be moving
because the hand bumped it: a person does not read that as the robot acting."""

BUMP_MEMORY = 2.0
"""Seconds after a bump during which the person still puts an arm's motion down to it."""


class ArmWatch:
    """What a person has seen the arms do lately.

    ``projection``: the person also projects each arm's seen motion as a social force
    ellipse with these parameters (:meth:`projected`); None: they do not (and pay nothing).
    """

    def __init__(self, projection: SocialForceParams | None = None) -> None:
        self._ends: dict[str, deque[tuple[float, FloatArray]]] = {}
        self._still_since: dict[str, float] = {}
        self._speeds: dict[str, float] = {}
        self._bumped: dict[str, float] = {}
        self.projection = projection
        self._projections: dict[str, SocialForceEstimator] = {}
        self._seen_at: float | None = None

    def see(self, view: PersonView) -> None:
        """Take in one view."""
        for name, arm in view.arms.items():
            if float(np.linalg.norm(arm.links[:, :2] - view.hand[:2], axis=1).min()) < TOUCHING:
                self._bumped[name] = view.t
            trail = self._ends.setdefault(name, deque())
            trail.append((view.t, np.array(arm.end[:2])))
            if self.projection is not None:
                projected = self._projections.get(name)
                if projected is None:
                    projected = self._projections[name] = SocialForceEstimator(self.projection)
                projected.add(view.t, arm.end[:2])
            while trail and view.t - trail[0][0] > MEMORY:
                trail.popleft()
            speed = arm.speed
            self._speeds[name] = speed
            if speed > MOVING_SPEED:
                self._still_since.pop(name, None)
            else:
                self._still_since.setdefault(name, view.t)
        self._seen_at = view.t

    def moving(self, arm: str) -> bool:
        """Whether ``arm`` is seen to move now."""
        return self._speeds.get(arm, 0.0) > MOVING_SPEED

    def bumped(self, t: float) -> set[str]:
        """The arms the person's hand touched (or came close to) in the last
        ``BUMP_MEMORY`` seconds, as of ``t``."""
        return {name for name, at in self._bumped.items() if t - at <= BUMP_MEMORY}

    @property
    def any_moving(self) -> bool:
        return any(speed > MOVING_SPEED for speed in self._speeds.values())

    def quiet_for(self, t: float) -> float:
        """Seconds every arm has been still, as of ``t`` (0 while one moves)."""
        if self.any_moving or not self._still_since:
            return 0.0
        return t - max(self._still_since.values())

    def heads_for(self, arm: str, place: FloatArray) -> bool:
        """Whether ``arm`` is moving at ``place``, or has been closing in on it."""
        trail = self._ends.get(arm)
        if not trail or not self.moving(arm):
            return False
        now = float(np.linalg.norm(trail[-1][1] - place[:2]))
        if now <= NEAR:
            return True
        farthest = max(float(np.linalg.norm(end - place[:2])) for _, end in trail)
        return farthest - now >= CLOSING

    def projected(self, arm: str, place: FloatArray) -> float:
        """The force (in [0, 1]) of ``arm``'s projected motion at ``place`` as last seen: its
        gripper end's social force ellipse there; 0 while the arm is still, or when this
        person does not project."""
        estimator = self._projections.get(arm)
        if estimator is None or self._seen_at is None or not self.moving(arm):
            return 0.0
        return float(estimator.value(np.asarray(place, dtype=np.float64)[:2], self._seen_at)[0])

    def heading(
        self, places: Mapping[str, FloatArray], exclude: Collection[str] = ()
    ) -> str | None:
        """The place (by key) some moving arm (not in ``exclude``) heads for, nearest first;
        ``None`` if none."""
        best: tuple[float, str] | None = None
        for arm, trail in self._ends.items():
            if not trail or arm in exclude:
                continue
            for key, place in places.items():
                if self.heads_for(arm, place):
                    distance = float(np.linalg.norm(trail[-1][1] - place[:2]))
                    if best is None or distance < best[0]:
                        best = (distance, key)
        return None if best is None else best[1]
