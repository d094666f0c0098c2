"""The robot's own social force: each arm's end effector read as a hand (docs/design.md §2).

The paper projects the social force of the human's hand; its future work correlates "the
robot's own projected social force values" with what happens on the table. ``ArmForces`` gives
each arm the human's estimator, with the episode's own ``SocialForceParams``, fed with the
arm's tool centre point in the table plane (x, y). It is fed only while the TCP moves (faster
than ``STILL_SPEED``): an arm that stands still sends no samples, so it has no ellipse until
it moves, and its ellipse goes once its last motion has left the window, as an agent's does
when its samples stop (``SocialForceField`` asked with ``now``).

:class:`~cobench.runtime.recording.publisher.EpisodePublisher` feeds it after every tick and
publishes it on ``/social_force/robot`` (:func:`robot_force_message`) at the state's rate, so
only a demo or a recorded run pays for it; the planner never reads it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from cobench.socialforce import Ellipse, SocialForceField, SocialForceParams

STILL_SPEED = 0.005
"""m/s: a TCP slower than this between two samples is still and feeds no sample (ours; an
idle simulated arm's TCP does not move at all, and a commanded one passes this within 20 ms
of setting off)."""


class ArmForces:
    """Each arm's social force from its TCP's motion (see the module doc).

    Args:
        params: the estimator's parameters (the human's, so both read alike).
        arms: the arms' names, in the order they are published.
        still_speed: below this TCP speed (m/s) an arm feeds no sample.
    """

    def __init__(
        self,
        params: SocialForceParams,
        arms: Iterable[str],
        *,
        still_speed: float = STILL_SPEED,
    ) -> None:
        self.arms = tuple(arms)
        self.still_speed = still_speed
        self.field = SocialForceField(params, dims=2)
        """One estimator per arm, keyed by the arm's name (only arms that have moved)."""
        self._last: dict[str, tuple[float, np.ndarray]] = {}

    def add(self, arm: str, t: float, tcp: ArrayLike) -> None:
        """Take ``arm``'s TCP (world frame, m) at simulated time ``t`` (s): its (x, y) is a
        sample when it moved faster than ``still_speed`` in the table plane since the arm's
        previous TCP. A time not after the previous one (the same tick published again) is
        left out; a time or a position that is not finite is refused (``ValueError``) and
        changes nothing."""
        position = np.asarray(tcp, dtype=np.float64)
        if not math.isfinite(t) or position.shape[-1:] != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(
                f"arm {arm!r}: expected a finite time and TCP (x, y, z), got {t!r}, {tcp!r}"
            )
        last = self._last.get(arm)
        if last is not None and t <= last[0]:
            return
        self._last[arm] = (t, position)
        if last is not None and _speed(last, t, position) > self.still_speed:
            self.field.add(arm, t, position[:2])

    def ellipses(self, t: float) -> dict[str, Ellipse | None]:
        """Each arm's ellipse at ``t`` (None: too few samples of motion in the window)."""
        found = self.field.ellipses(now=t)
        return {arm: found.get(arm) for arm in self.arms}


def _speed(last: tuple[float, np.ndarray], t: float, position: np.ndarray) -> float:
    """The TCP's speed (m/s) in the table plane from the previous ``(time, position)`` to
    ``position`` at ``t``."""
    then, before = last
    return float(np.linalg.norm(position[:2] - before[:2])) / (t - then)


def robot_force_message(t: float, ellipses: dict[str, Ellipse | None]) -> dict[str, Any]:
    """``/social_force/robot``: ``{"t", "arms": {arm: Ellipse.to_dict() or None}}``."""
    return {
        "t": t,
        "arms": {arm: None if e is None else e.to_dict() for arm, e in ellipses.items()},
    }
