"""The fig4 instructor: leads a student robot through the task in an order of their own.

The instructor draws a valid order of the task's steps (``docs/people.md``) and, step by
step, waits for the arms to be still, gestures at the step's place (the block to locate, the
block to push, the piece to pick, the top of the bases, the arm's rest), and watches the arms:
one heading for that place means the robot took the step; one heading for another step's place
means it took the wrong one, and the instructor gestures again to correct it. The step counts
as done once the tablet shows it done.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from cobench.scenarios.people.knowledge import (
    arm_homes,
    draw_valid_order,
    step_destination,
    step_place,
)
from cobench.scenarios.people.person import GESTURE_SECONDS, Person
from cobench.scenarios.people.traits import MotorTraits
from cobench.scenarios.people.view import PersonView

QUIET = 0.5
"""Seconds the arms must be still before the instructor shows the next step."""

NOTHING_HAPPENS = 4.0
"""Seconds of still arms, the step not under way, after which the instructor shows it again."""


class Instructor(Person):
    """fig4's person: gestures at each step of their order until the robot takes it."""

    def __init__(
        self,
        traits: MotorTraits,
        rng: np.random.Generator,
        order: tuple[str, ...] | None = None,
        homes: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        super().__init__("instructor", traits, rng)
        self.approach = traits.draw_side(rng)
        self.order: tuple[str, ...] | None = order
        self._index = 0
        self._homes: dict[str, np.ndarray] = {} if homes is None else dict(homes)
        """Where the arms rest, by role (seen at the first view unless given: a person who
        saw the arms at rest before knows it)."""
        self._tries = 0
        self._told = False

    @property
    def step(self) -> str | None:
        """The step the instructor means now."""
        assert self.order is not None
        return self.order[self._index] if self._index < len(self.order) else None

    def decide(self, view: PersonView) -> None:
        tablet = view.tablet
        if self.order is None or not self._homes or not self._told:
            # the first view: where the arms rest, and the order meant
            if not self._homes:
                self._homes = arm_homes(view, tablet.roles)
            if self.order is None:
                self.order = draw_valid_order(tablet, self.rng)
            self.report("intent", None, order=list(self.order))
            self._told = True
        while self.step is not None and tablet.done(self.step):
            self._index += 1  # done (by the robot, or before it was shown): the next one
            self.state = "next"
        step = self.step
        if step is None:
            if self.state != "finished" and not view.hand_busy:
                self.rest(view)
                self.state = "finished"
            return
        getattr(self, f"_on_{self.state}")(view, step)

    def _places(self, view: PersonView) -> dict[str, np.ndarray]:
        assert self.order is not None
        tablet = view.tablet
        return {s: step_place(view, s, self._homes) for s in self.order if not tablet.done(s)}

    def _on_start(self, view: PersonView, step: str) -> None:
        self.state = "next"

    def _on_next(self, view: PersonView, step: str) -> None:
        if self.watch.quiet_for(view.t) < QUIET or view.hand_busy:
            return
        self.react(view.t)
        self.state = "about_to"

    def _on_about_to(self, view: PersonView, step: str) -> None:
        if not self.awake(view.t):
            return
        self._tries += 1
        self._gesture(view, step)

    def _gesture(self, view: PersonView, step: str) -> None:
        place = step_place(view, step, self._homes)
        self.report("gesture", step, target=[round(float(v), 4) for v in place[:2]])
        self.gesture_at(
            view,
            place,
            f"gesture at {step}",
            seconds=GESTURE_SECONDS,
            then=step_destination(view, step),
        )
        self.state = "gesturing"

    def _on_gesturing(self, view: PersonView, step: str) -> None:
        heading = self.watch.heading(self._places(view), exclude=self.watch.bumped(view.t))
        if heading == step or view.tablet.status(step) == "active":
            self.report("seen_taken", step)
            self.rest(view)
            self.state = "taken"
        elif heading is not None:
            self.report("correct", step, wrong=heading)
            self._gesture(view, step)
        elif not view.hand_busy:
            self._tries += 1
            self._gesture(view, step)

    def _on_taken(self, view: PersonView, step: str) -> None:
        heading = self.watch.heading(self._places(view), exclude=self.watch.bumped(view.t))
        under_way = view.tablet.status(step) == "active"
        if heading is not None and heading != step and not under_way:
            self.report("correct", step, wrong=heading)
            self._gesture(view, step)
        elif not under_way and self.watch.quiet_for(view.t) > NOTHING_HAPPENS:
            self._gesture(view, step)  # it did not take it after all: show it again
