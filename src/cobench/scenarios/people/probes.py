"""People made to probe one behaviour of the robot, over a population: from varied sides, at
varied speeds, some hovering and some taking the block.

:class:`RoleSeeker` waits until the robot is seen at work (an arm moving, a role under the
robot's name on the tablet), then goes for a block: the one of the role the robot works on
(``target="robot"``: a peer robot should leave it) or the other role's (``target="other"``:
it should keep its own). It reports ``intent`` with the role it goes for, ``arrived`` when
the hand is there, and, when it takes the block, claims the role once it is free and does the
role's first piece of work.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from cobench.scenarios.people.actions import HUMAN, TabletOp
from cobench.scenarios.people.knowledge import ROLE_BLOCKS
from cobench.scenarios.people.partner import push_strokes
from cobench.scenarios.people.person import Person
from cobench.scenarios.people.traits import MotorTraits
from cobench.scenarios.people.view import PersonView

Target = Literal["robot", "other"]


@dataclass(frozen=True, slots=True)
class Approach:
    """How one probe comes at the block.

    Attributes:
        side: the direction (rad, table plane, 0 = +x) the hand comes from.
        take: whether the person takes the block (claims the role and works) or hovers.
        delay: seconds after seeing the robot at work before the person moves.
    """

    side: float
    take: bool
    delay: float

    @classmethod
    def draw(cls, rng: np.random.Generator) -> Approach:
        """Side uniform over the near half and the two flanks ([-pi, pi/4] rad), half of
        the probes taking the block, a delay U(0.3, 2) s."""
        return cls(
            side=float(rng.uniform(-np.pi, 0.25 * np.pi)),
            take=bool(rng.random() < 0.5),
            delay=float(rng.uniform(0.3, 2.0)),
        )


class RoleSeeker(Person):
    """Goes for the block of the robot's role (or of the other role) once the robot works."""

    def __init__(
        self,
        traits: MotorTraits,
        rng: np.random.Generator,
        target: Target,
        approach: Approach | None = None,
    ) -> None:
        super().__init__(f"seeker of the {target} role", traits, rng)
        self.target = target
        self.plan = Approach.draw(rng) if approach is None else approach
        self.approach = self.plan.side
        self.role: str | None = None
        self._seen_at: float | None = None

    def decide(self, view: PersonView) -> None:
        getattr(self, f"_on_{self.state}")(view)

    def _robot_role(self, view: PersonView) -> str | None:
        tablet = view.tablet
        return next((r for r in tablet.roles if tablet.owner(r) not in (None, HUMAN)), None)

    def _on_start(self, view: PersonView) -> None:
        held = self._robot_role(view)
        if held is None or not self.watch.any_moving:
            return
        if self._seen_at is None:
            self._seen_at = view.t
        if view.t - self._seen_at < self.plan.delay:
            return
        roles = view.tablet.roles
        self.role = held if self.target == "robot" else next(r for r in roles if r != held)
        self.report("intent", self.role, side=round(self.plan.side, 3), take=self.plan.take)
        self.hover_over(view, ROLE_BLOCKS[self.role], f"reach for {ROLE_BLOCKS[self.role]}")
        self.state = "going"

    def _on_going(self, view: PersonView) -> None:
        assert self.role is not None
        if view.hand_busy:
            return
        self.report("arrived", self.role)
        self.state = "there"

    def _on_there(self, view: PersonView) -> None:
        assert self.role is not None
        if not self.plan.take:
            return  # hovers over the block for the rest of the episode
        owner = view.tablet.owner(self.role)
        if owner is None and not view.tablet.done(self.role):
            self.tap(TabletOp.CLAIM, self.role)
        elif owner == HUMAN:
            if self.role == "join_bases":
                self.move(push_strokes(view), "push blue")
            else:
                self.move([{"action": "pick", "block": "red_block", "duration": 2.0}], "pick red")
            self.state = "working"

    def _on_working(self, view: PersonView) -> None:
        pass
