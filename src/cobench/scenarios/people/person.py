"""What the shipped simulated people share: a state machine over their own memory, a
reaction time, and the motions and tablet taps they answer a view with.

Subclasses implement :meth:`Person.decide`; inside it they call :meth:`move` (and the motion
helpers built on it), :meth:`tap` and :meth:`report`, which :meth:`Person.act` collects into
the tick's :class:`~cobench.scenarios.people.actions.PersonActions`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobench.scenarios.people.actions import (
    HandCommand,
    HandMotion,
    PersonActions,
    TabletOp,
    TabletRequest,
)
from cobench.scenarios.people.traits import MotorTraits
from cobench.scenarios.people.view import PersonView
from cobench.scenarios.people.watching import ArmWatch
from cobench.scene import layout

FloatArray = NDArray[np.float64]

POINT_HEIGHT = 0.14
"""A person pointing holds their hand this high above the table (m)."""

GESTURE_AMPLITUDE = 0.05
"""A gesture's sweep either side of what it points at (m)."""

GESTURE_SECONDS = 3.0
"""How long one gesture lasts before the person tries again (s)."""

HOVER = 0.06
"""A hand going for a block stops this high above its top (m)."""

APPROACH_RADIUS = 0.18
"""A person coming at a place from a chosen side passes this far (m) from it first."""


class Person:
    """A simulated person: motor traits, a seeded generator, what they saw, and a state."""

    def __init__(self, name: str, traits: MotorTraits, rng: np.random.Generator) -> None:
        self.name = name
        self.traits = traits
        self.rng = rng
        self.state = "start"
        self.approach: float | None = None
        """The side (rad, table plane, 0 = +x) this person comes at places from; ``None``:
        straight from where the hand is."""
        self.watch = ArmWatch()
        self._wake = 0.0
        self._hand: HandCommand | None = None
        self._taps: list[TabletRequest] = []
        self._reports: list[dict[str, Any]] = []

    # -- the protocol -------------------------------------------------------------------

    def act(self, view: PersonView) -> PersonActions:
        """Take in ``view``, decide, and return what was decided."""
        self.watch.see(view)
        self.decide(view)
        out = PersonActions(self._hand, tuple(self._taps), tuple(self._reports))
        self._hand, self._taps, self._reports = None, [], []
        return out

    def decide(self, view: PersonView) -> None:
        """One perception tick: update the state, issue motions, taps and reports."""
        raise NotImplementedError

    # -- timing ---------------------------------------------------------------------------

    def react(self, t: float) -> None:
        """Act again only after a reaction time from ``t``."""
        self._wake = t + self.traits.reaction_time(self.rng)

    def awake(self, t: float) -> bool:
        return t >= self._wake

    # -- the hand -------------------------------------------------------------------------

    def move(self, steps: Sequence[Mapping[str, Any]], label: str) -> None:
        """Play ``steps`` (script actions) from where the hand is."""
        self._hand = HandMotion(tuple(steps), label, self.traits.aim_noise)

    def reach_steps(self, here: FloatArray, target: Sequence[float]) -> list[dict[str, Any]]:
        """A minimum-jerk reach to ``target`` (x, y, z) at this person's speed, maybe after
        a hesitation, coming at it from the person's ``approach`` side if they have one."""
        steps: list[dict[str, Any]] = []
        pause = self.traits.pause_before_reach(self.rng)
        if pause > 0:
            steps.append({"action": "pause", "duration": pause, "label": "hesitates"})
        via = self._via(here, target)
        if via is not None:
            distance = float(np.linalg.norm(via - here))
            steps.append(
                {
                    "action": "reach",
                    "target": [float(v) for v in via],
                    "duration": self.traits.reach_time(distance),
                }
            )
            here = via
        distance = float(np.linalg.norm(np.asarray(target) - here))
        steps.append(
            {
                "action": "reach",
                "target": [float(v) for v in target],
                "duration": self.traits.reach_time(distance),
            }
        )
        return steps

    def _via(self, here: FloatArray, target: Sequence[float]) -> FloatArray | None:
        """The point the hand passes on its way to ``target`` from the ``approach`` side
        (``None``: no side chosen, the hand is already close, or the point is out of reach)."""
        if self.approach is None:
            return None
        goal = np.asarray(target, dtype=np.float64)
        if float(np.linalg.norm(goal[:2] - here[:2])) < APPROACH_RADIUS:
            return None
        side = np.array([np.cos(self.approach), np.sin(self.approach)]) * APPROACH_RADIUS
        via = np.array([goal[0] + side[0], goal[1] + side[1], max(goal[2], here[2]) + 0.04])
        return via if layout.within_hand_bounds(tuple(via)) is None else None

    def gesture_at(
        self,
        view: PersonView,
        place: FloatArray,
        label: str,
        seconds: float = GESTURE_SECONDS,
        then: FloatArray | None = None,
    ) -> None:
        """Reach towards ``place`` (table plane) and gesture at it: "there!"; with ``then``,
        gesture on from there to ``then`` ("that, to there"), for the last 40 % of the time."""
        here = view.hand
        via = self._via(here, [*place[:2], POINT_HEIGHT])
        direction = place[:2] - (here[:2] if via is None else via[:2])
        unit = direction / max(float(np.linalg.norm(direction)), 1e-6)
        near = [*(place[:2] - unit * GESTURE_AMPLITUDE), POINT_HEIGHT]
        first = seconds if then is None else 0.6 * seconds
        steps = [
            *self.reach_steps(here, near),
            {
                "action": "gesture",
                "target": [*map(float, place[:2]), POINT_HEIGHT],
                "duration": first,
            },
        ]
        if then is not None:
            target = [*map(float, then[:2]), POINT_HEIGHT]
            steps.append({"action": "gesture", "target": target, "duration": seconds - first})
        self.move(steps, label)

    def hover_over(self, view: PersonView, block: str, label: str) -> None:
        """Reach for ``block`` and keep the hand just above it."""
        where = view.block(block)
        top = layout.block(block).half_size[2] * 2
        self.move(self.reach_steps(view.hand, [where[0], where[1], top + HOVER]), label)

    def rest(self, view: PersonView) -> None:
        """Back to where the hand rests, above the near edge."""
        self.move(self.reach_steps(view.hand, layout.HAND_START), "rest")

    # -- the tablet and the log -----------------------------------------------------------

    def tap(self, op: TabletOp, node: str) -> None:
        self._taps.append(TabletRequest(op, node))

    def complete_steps(self, view: PersonView, role: str) -> None:
        """Report every unfinished step of ``role`` done on the tablet, in order."""
        for step in view.tablet.steps(role):
            status = view.tablet.status(step)
            if status == "done":
                continue
            if status in ("available", "claimed", "failed"):
                self.tap(TabletOp.START, step)
            self.tap(TabletOp.COMPLETE, step)
            self.report("skill_done", step)

    def report(self, kind: str, node: str | None, **extra: Any) -> None:
        """Log what the person meant or did (the robot never sees this)."""
        self._reports.append({"type": kind, "node": node, **extra})
