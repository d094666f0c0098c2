"""The fig5 partner: a peer at the table with a role of their own in mind.

Drawn per episode (``docs/people.md``): the role they prefer, how long they take before they
start, how likely they are to yield when they see an arm already going for the same block
(compliance), whether they change their mind half way, and how long they wait at a block
the robot holds. They do their role's work with their hand (push the blue base against the
green one; pick the top piece up, wait for the bases to be joined, put it across them) and
tap the role's steps done on the tablet only once they see the result on the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cobench.scenarios.people.actions import HUMAN, TabletOp
from cobench.scenarios.people.knowledge import ROLE_BLOCKS, bases_top, join_site, world_state
from cobench.scenarios.people.person import Person
from cobench.scenarios.people.traits import MotorTraits
from cobench.scenarios.people.view import PersonView
from cobench.scenarios.people.watching import ArmWatch
from cobench.scene import layout, predicates
from cobench.socialforce import SocialForceParams

ALIGN_TOLERANCE = 0.008
"""Blue this far (m) or more across from green is first pushed sideways into line."""

PUSHES = 4
"""How many pushes before the partner gives the join up."""

PROJECTED_YIELD = 0.3
"""A partner who reads the arms by their social force sees an arm going for their block once
its force there reaches this: the block lies well inside the arm's ellipse."""


@dataclass(frozen=True, slots=True)
class PartnerIntent:
    """What one partner wants and how they go about it.

    Attributes:
        role: the role they mean to do (``join_bases`` or ``place_top``).
        start_delay: seconds before they start.
        compliance: probability they yield on seeing an arm already going for their block.
        change_mind: whether they switch role once, half way to the block.
        patience: seconds they wait at a block the robot holds before turning to the other role.
    """

    role: str
    start_delay: float
    compliance: float
    change_mind: bool
    patience: float

    @classmethod
    def draw(cls, rng: np.random.Generator) -> PartnerIntent:
        """Role 50/50, start delay U(0.5, 4) s, compliance U(0, 1), a change of mind with
        probability 0.15, patience U(1, 3) s."""
        role = ("join_bases", "place_top")[int(rng.integers(2))]
        return cls(
            role=role,
            start_delay=float(rng.uniform(0.5, 4.0)),
            compliance=float(rng.uniform(0.0, 1.0)),
            change_mind=bool(rng.random() < 0.15),
            patience=float(rng.uniform(1.0, 3.0)),
        )


def _other(role: str) -> str:
    return "place_top" if role == "join_bases" else "join_bases"


class Partner(Person):
    """fig5's person: goes for their role, yields or waits when the robot is there first."""

    def __init__(
        self,
        traits: MotorTraits,
        rng: np.random.Generator,
        intent: PartnerIntent | None = None,
        projection: SocialForceParams | None = None,
    ) -> None:
        super().__init__("partner", traits, rng)
        if projection is not None:
            self.watch = ArmWatch(projection)
        self.intent = PartnerIntent.draw(rng) if intent is None else intent
        self.role = self.intent.role
        self._changed = False
        self._waited_since: float | None = None
        self._pushes = 0
        self._yields = 0

    def decide(self, view: PersonView) -> None:
        step = getattr(self, f"_on_{self.state}")
        step(view)

    # -- choosing and going -------------------------------------------------------------

    def _on_start(self, view: PersonView) -> None:
        if view.t >= self.intent.start_delay:
            self._go(view, self.role, "chose")

    def _go(self, view: PersonView, role: str, why: str) -> None:
        tablet = view.tablet
        if tablet.done(role) or tablet.owner(role) == HUMAN:
            self.state = "done" if tablet.done(role) else "working"
            return
        self.role = role
        self.report("intent", role, why=why)
        self.hover_over(view, ROLE_BLOCKS[role], f"reach for {ROLE_BLOCKS[role]}")
        self._waited_since = None
        self.state = "going"

    def _robot_going_for(self, view: PersonView, role: str) -> bool:
        """Whether an arm is seen going for the role's block: closing in on it, or, for a
        partner who reads the arms by their social force, its gripper's ellipse covering the
        block (the way the robot reads the person's hand)."""
        block = view.block(ROLE_BLOCKS[role])
        watch = self.watch
        if watch.projection is not None:
            return any(watch.projected(arm, block) >= PROJECTED_YIELD for arm in view.arms)
        return any(watch.heads_for(arm, block) for arm in view.arms)

    def _on_going(self, view: PersonView) -> None:
        tablet = view.tablet
        if tablet.owner(self.role) is None and not tablet.done(self.role):
            self.tap(TabletOp.CLAIM, self.role)  # free: take it on the tablet as I go
        other = _other(self.role)
        free_other = not view.tablet.done(other) and view.tablet.owner(other) is None
        if self.intent.change_mind and not self._changed and free_other:
            block = view.block(ROLE_BLOCKS[self.role])
            if float(np.linalg.norm(view.hand[:2] - block[:2])) < 0.5 * self._start_distance(view):
                self._changed = True
                self._go(view, other, "changed mind")
                return
        if self._robot_going_for(view, self.role) and free_other and self._yields == 0:
            self._yields += 1
            if self.rng.random() < self.intent.compliance:
                self._go(view, other, "saw the arm going for it")
                return
        if tablet.owner(self.role) == HUMAN:
            self.state = "working"
        elif not view.hand_busy:
            self.report("arrived", self.role, owner=tablet.owner(self.role))
            self.state = "waiting"
            self._waited_since = view.t

    def _start_distance(self, view: PersonView) -> float:
        block = view.block(ROLE_BLOCKS[self.role])
        return float(np.linalg.norm(np.asarray(layout.HAND_START[:2]) - block[:2]))

    def _on_waiting(self, view: PersonView) -> None:
        tablet = view.tablet
        owner = tablet.owner(self.role)
        if tablet.done(self.role):
            self.rest(view)
            self.state = "done"
        elif owner == HUMAN:
            self.state = "working"
        elif owner is None:
            self.tap(TabletOp.CLAIM, self.role)
        elif self._waited_since is not None and view.t - self._waited_since > self.intent.patience:
            other = _other(self.role)
            if not tablet.done(other) and tablet.owner(other) is None:
                self._go(view, other, "the robot kept it")
            else:
                self.rest(view)
                self.state = "done"

    # -- doing the work -----------------------------------------------------------------

    def _on_working(self, view: PersonView) -> None:
        if view.hand_busy:
            return
        world = world_state(view)
        if self.role == "join_bases":
            if predicates.bases_joined(world):
                self._finish(view)
            elif self._pushes >= PUSHES:
                self._give_up(view)
            else:
                self._pushes += 1
                self.move(push_strokes(view), "push blue")
        elif view.holding != "red_block":
            if predicates.red_on_top(world):
                self._finish(view)
            elif self._pushes >= PUSHES:
                self._give_up(view)
            else:
                self._pushes += 1
                self.move([{"action": "pick", "block": "red_block", "duration": 2.0}], "pick red")
        elif predicates.bases_joined(world):
            top = [*bases_top(view), 2 * layout.BASE_HALF[2]]
            self.move([{"action": "place", "to": top, "duration": 3.0}], "place red")
        # else: holding the top piece, waiting for the bases to be joined

    def _finish(self, view: PersonView) -> None:
        self.rest(view)
        self.complete_steps(view, self.role)
        self.state = "done"

    def _give_up(self, view: PersonView) -> None:
        self.rest(view)
        self.tap(TabletOp.RELEASE, self.role)
        self.report("give_up", self.role)
        self.state = "done"

    def _on_done(self, view: PersonView) -> None:
        pass


def push_strokes(view: PersonView) -> list[dict[str, object]]:
    """A sideways push to line blue up with green when it is off the line (a diagonal push
    makes a cube slew), then a push along the line until blue touches green."""
    blue, green = view.block("blue_block"), view.block("green_block")
    strokes: list[dict[str, object]] = []
    if abs(blue[1] - green[1]) > ALIGN_TOLERANCE:
        to = [float(blue[0]), float(green[1])]
        strokes.append({"action": "push", "block": "blue_block", "to": to, "duration": 2.5})
    join = [float(v) for v in join_site(view)]
    strokes.append({"action": "push", "block": "blue_block", "to": join, "duration": 4.0})
    return strokes
