"""A person at the browser: the hand goes where their last drag put it, and the tablet is
theirs to use through the tablet page (not through this object)."""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence

from cobench.scenarios.people.actions import NOTHING, HandTo, PersonActions
from cobench.scenarios.people.person import POINT_HEIGHT
from cobench.scenarios.people.view import PersonView
from cobench.scene import layout


class RemotePerson:
    """The :class:`~cobench.scenarios.people.actions.Human` of a live demo driven by a browser."""

    name = "remote"

    def __init__(self) -> None:
        self._target: tuple[float, float, float] | None = None
        self._lock = threading.Lock()

    def command(self, position: Sequence[float]) -> None:
        """Move the hand to ``position`` ((x, y) at pointing height, or (x, y, z), m).
        Safe to call from any thread; ``ValueError`` if it is outside the hand's reach."""
        point = [float(v) for v in position]
        if len(point) not in (2, 3) or not all(math.isfinite(v) for v in point):
            raise ValueError(f"a hand command is (x, y) or (x, y, z) in m, got {position!r}")
        if len(point) == 2:
            point.append(POINT_HEIGHT)
        problem = layout.within_hand_bounds(tuple(point))
        if problem is not None:
            raise ValueError(f"the hand cannot go to {point}: {problem}")
        with self._lock:
            self._target = (point[0], point[1], point[2])

    def act(self, view: PersonView) -> PersonActions:
        with self._lock:
            target, self._target = self._target, None
        return NOTHING if target is None else PersonActions(hand=HandTo(target))
