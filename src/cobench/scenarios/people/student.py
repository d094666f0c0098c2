"""The fig6 student: watches the robot's demonstrations and, once they have learned a lesson,
does it themselves on the blocks.

The lesson being taught is the step the tablet shows active under the robot. The student adds
up the time they have watched an arm demonstrating near the lesson's place and, after a
minimum, learns with a probability per further second watched, both drawn per person
(:class:`LearnerModel`, ``docs/people.md``): nothing here knows how many stages the robot's
skill has. Once they have learned, they wait for the arm to be out of the way and do the step:
touch the blue block, push it against the green one, lift the top piece, put it across the
bases. They step back when the tablet shows the lesson done; if it stays undone, they try
again, and go back to watching when the robot starts demonstrating again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cobench.scenarios.people.knowledge import STEP_BLOCKS, arm_homes, bases_top, step_place
from cobench.scenarios.people.partner import push_strokes
from cobench.scenarios.people.person import Person
from cobench.scenarios.people.traits import MotorTraits
from cobench.scenarios.people.view import PersonView
from cobench.scene import layout

CLEAR = 0.15
"""The student goes in only when every gripper end is this far (m) from the lesson's place."""

SHOWN_WITHIN = 0.2
"""An arm moving this close (m) to the lesson's place is demonstrating it to the student."""

WATCH_CHUNK = 1.0
"""Each further second of demonstration watched, a student who can learn may have learned."""

RETRY_AFTER = 6.0
"""Seconds after finishing a try before the student tries the lesson again."""

TOUCH = 0.025
"""A hand touching a block is this high (m) above its top."""

LIFT = 0.12
"""A student lifting the top piece raises their hand this high (m)."""


@dataclass(frozen=True, slots=True)
class LearnerModel:
    """How one student learns from watching.

    Attributes:
        min_watch: seconds of demonstration to watch before a lesson can be learned.
        p_learn: probability of learning it with each further ``WATCH_CHUNK`` watched.
    """

    min_watch: float
    p_learn: float

    def __post_init__(self) -> None:
        if not self.min_watch >= 0 or not 0 < self.p_learn <= 1:
            raise ValueError(
                f"LearnerModel needs min_watch >= 0 s and p_learn in (0, 1], got {self!r}"
            )

    @classmethod
    def draw(cls, rng: np.random.Generator) -> LearnerModel:
        """Minimum watching U(1, 5) s, learning probability U(0.2, 0.6) a chunk."""
        return cls(float(rng.uniform(1.0, 5.0)), float(rng.uniform(0.2, 0.6)))


class Student(Person):
    """fig6's person: learns each lesson from the rounds they watch, then does it."""

    def __init__(
        self, traits: MotorTraits, rng: np.random.Generator, learner: LearnerModel | None = None
    ) -> None:
        super().__init__("student", traits, rng)
        self.approach = traits.draw_side(rng)
        self.learner = LearnerModel.draw(rng) if learner is None else learner
        self.lesson: str | None = None
        self._watched = 0.0
        self._chunks = 0
        self._last_t: float | None = None
        self._homes: dict[str, np.ndarray] = {}
        self._finished_at: float | None = None
        self._picked_from: np.ndarray | None = None

    def decide(self, view: PersonView) -> None:
        if not self._homes:  # the first view: where the arms rest
            self._homes = arm_homes(view, view.tablet.roles)
        self._decide(view)
        self._last_t = view.t

    def _decide(self, view: PersonView) -> None:
        lesson = self._taught(view)
        if lesson != self.lesson and self.state in ("watching", "start", "learned"):
            self.lesson, self._watched, self._chunks = lesson, 0.0, 0
            self.state = "watching" if lesson is not None else "start"
        getattr(self, f"_on_{self.state}")(view)

    def _taught(self, view: PersonView) -> str | None:
        """The step the tablet shows active under another agent."""
        tablet = view.tablet
        for step in tablet.steps():
            node = tablet.nodes[step]
            if node.status == "active" and node.owner not in (None, "human"):
                return step
        return None

    def _on_start(self, view: PersonView) -> None:
        pass

    def _on_watching(self, view: PersonView) -> None:
        assert self.lesson is not None
        place = step_place(view, self.lesson, self._homes)
        dt = 0.0 if self._last_t is None else view.t - self._last_t
        if any(
            self.watch.moving(name)
            and float(np.linalg.norm(arm.end[:2] - place[:2])) <= SHOWN_WITHIN
            for name, arm in view.arms.items()
        ):
            self._watched += dt
        while self._watched >= self.learner.min_watch + self._chunks * WATCH_CHUNK:
            self._chunks += 1
            if self.rng.random() < self.learner.p_learn:
                self.report("learned", self.lesson, watched=round(self._watched, 2))
                self.state = "learned"
                return

    def _on_learned(self, view: PersonView) -> None:
        assert self.lesson is not None
        place = step_place(view, self.lesson, self._homes)
        clear = all(
            float(np.linalg.norm(arm.end[:2] - place[:2])) > CLEAR for arm in view.arms.values()
        )
        if clear and not view.hand_busy:
            self.react(view.t)
            self.state = "about_to"

    def _on_about_to(self, view: PersonView) -> None:
        if self.awake(view.t):
            self._do(view)

    def _do(self, view: PersonView) -> None:
        lesson = self.lesson
        assert lesson is not None
        self.report("take_up", lesson)
        if lesson == "locate_blue":
            blue = view.block("blue_block")
            top = 2 * layout.BASE_HALF[2] + TOUCH
            self.move(self.reach_steps(view.hand, [blue[0], blue[1], top]), "touch blue")
        elif lesson == "push_blue":
            self.move(push_strokes(view), "push blue")
        elif lesson in ("pickup_red", "place_red"):
            self._picked_from = np.array(view.block("red_block"))
            red = self._picked_from
            steps: list[dict[str, object]] = []
            if view.holding != "red_block":
                steps.append({"action": "pick", "block": "red_block", "duration": 2.0})
            if lesson == "pickup_red":
                steps.append(
                    {
                        "action": "reach",
                        "target": [float(red[0]), float(red[1]), LIFT],
                        "duration": 1.0,
                    }
                )
            else:
                onto = [*bases_top(view), 2 * layout.BASE_HALF[2]]
                steps.append({"action": "place", "to": onto, "duration": 3.0})
            self.move(steps, lesson.replace("_", " "))
        else:
            place = step_place(view, lesson, self._homes) if lesson in STEP_BLOCKS else None
            if place is None:
                self.rest(view)
            else:
                point = [float(place[0]), float(place[1]), LIFT]
                self.move(self.reach_steps(view.hand, point), lesson)
        self._finished_at = None
        self.state = "doing"

    def _on_doing(self, view: PersonView) -> None:
        assert self.lesson is not None
        if view.tablet.done(self.lesson):
            self._step_back(view)
            return
        if view.hand_busy:
            return
        if self._finished_at is None:
            self._finished_at = view.t
        if self.watch.any_moving and self._near_arm(view):
            self._step_back(view)  # the robot is demonstrating again: watch once more
        elif view.t - self._finished_at > RETRY_AFTER:
            self._do(view)

    def _near_arm(self, view: PersonView) -> bool:
        assert self.lesson is not None
        place = step_place(view, self.lesson, self._homes)
        return any(self.watch.heads_for(arm, place) for arm in view.arms)

    def _step_back(self, view: PersonView) -> None:
        """Back to rest: putting the top piece back first if it was only to be lifted."""
        if view.holding == "red_block" and self.lesson == "pickup_red":
            where = self._picked_from if self._picked_from is not None else view.block("red_block")
            self.move(
                [
                    {"action": "place", "to": [float(where[0]), float(where[1])], "duration": 2.5},
                    *self.reach_steps(np.asarray(where), layout.HAND_START),
                ],
                "put red back",
            )
        else:
            self.rest(view)
        self.lesson = None
        self.state = "start"
