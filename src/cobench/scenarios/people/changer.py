"""The ``roles`` scenario's person: one person who changes role half way through the task.

They take three roles in turn, each played by the shipped person of that role
(``docs/roles.md``):

1. **learn** (a student, :class:`~cobench.scenarios.people.student.Student`): they stand back
   and wait to be shown a step, watch, then do it; the phase ends once a step they took up
   shows done, or after ``patience`` seconds in which nobody showed them anything;
2. **teach** (an instructor, :class:`~cobench.scenarios.people.instructor.Instructor`): they
   gesture at the first ready step of the role they did not learn in (one who learned
   nothing: of the role with fewer steps done, the later one on a tie) until it shows done
   (or ``patience`` seconds pass);
3. **work** (a partner, :class:`~cobench.scenarios.people.partner.Partner`): they take the
   role nobody holds and do it themselves.

The task has two roles and one precondition, which fixes this order: a lesson must be a step
nobody else holds, and working alongside needs a role for each. A person who wants the job
finished does not wait for ever: once the arms have been still for ``FINISH_AFTER`` seconds
while they wait for a step of the robot's (``prompt``), or with the task not done and their
own part over (``finish``), they point at it (as an instructor), then carry on.

Everything they go by is in their view (the world, the arms, the tablet). ``phase`` reports
mark when each phase starts (``resumed`` when they go back to their work after a prompt):
the switch latency is measured from them (the robot never sees them).
"""

from __future__ import annotations

import numpy as np

from cobench.scenarios.people.actions import PersonActions
from cobench.scenarios.people.instructor import Instructor
from cobench.scenarios.people.knowledge import arm_homes, draw_valid_order
from cobench.scenarios.people.partner import Partner, PartnerIntent
from cobench.scenarios.people.person import Person
from cobench.scenarios.people.student import Student
from cobench.scenarios.people.traits import MotorTraits
from cobench.scenarios.people.view import PersonView, Tablet

PHASES = ("learn", "teach", "work")
"""The roles the person takes, in order."""

FINISH_AFTER = 5.0
"""Seconds of still arms, the task not done and their own part over, before the person
points at what is left."""


class RoleChanger(Person):
    """The ``roles`` scenario's person (see the module doc)."""

    def __init__(
        self, traits: MotorTraits, rng: np.random.Generator, patience: float | None = None
    ) -> None:
        super().__init__("changer", traits, rng)
        self.patience = float(rng.uniform(20.0, 30.0)) if patience is None else float(patience)
        """Seconds they give a phase before they move on without it."""
        self.phase = "start"
        self._sub: Person = Student(traits, rng)
        self._since = 0.0
        self._learned: str | None = None
        self._taught: str | None = None
        self._quiet_since: float | None = None
        self._partner: Person | None = None
        self._homes: dict[str, np.ndarray] = {}
        self._prompted: str | None = None
        self._phase_reports: list[dict[str, object]] = []

    @property
    def role(self) -> str:
        """The role the person takes now (``learn``, ``teach``, ``work`` or ``finish``)."""
        return self.phase

    def act(self, view: PersonView) -> PersonActions:
        self.watch.see(view)
        self._advance(view)
        actions = self._sub.act(view)
        for report in actions.reports:
            if report.get("type") == "take_up" and self.phase == "learn":
                self._learned = str(report.get("node"))
        if not self._phase_reports:
            return actions
        reports = (*self._phase_reports, *actions.reports)
        self._phase_reports = []
        return PersonActions(actions.hand, actions.tablet, reports)

    def decide(self, view: PersonView) -> None:  # the phases' people decide
        raise NotImplementedError

    def _start(self, view: PersonView, phase: str, sub: Person, **extra: object) -> None:
        self.phase, self._sub, self._since = phase, sub, view.t
        self._phase_reports.append({"type": "phase", "node": None, "phase": phase, **extra})

    def _advance(self, view: PersonView) -> None:
        tablet, t = view.tablet, view.t
        waited = t - self._since > self.patience
        if self.phase == "start":
            self._homes = arm_homes(view, tablet.roles)  # the arms at rest, as they start
            self._start(view, "learn", self._sub)
        elif self.phase == "learn":
            learned = self._learned is not None and tablet.done(self._learned)
            if learned or (waited and self._sub.state == "start"):
                step = _to_teach(tablet, self._learned)
                if step is not None:
                    self._taught = step
                    sub = Instructor(self.traits, self.rng, order=(step,), homes=self._homes)
                    self._start(view, "teach", sub, step=step)
        elif self.phase == "teach":
            assert self._taught is not None
            if (tablet.done(self._taught) or waited) and not view.hand_busy:
                role = next(
                    (r for r in tablet.roles if not tablet.done(r) and tablet.owner(r) is None),
                    None,
                )
                if role is not None:
                    intent = PartnerIntent(role, 0.5, 0.5, False, 2.0)
                    self._start(view, "work", Partner(self.traits, self.rng, intent), role=role)
        elif self.phase == "work":
            self._unstick(view)
        elif self.phase == "prompt":
            assert self._prompted is not None
            assert self._partner is not None
            if tablet.done(self._prompted):
                self._quiet_since = None
                self._start(view, "work", self._partner, resumed=True)

    def _quiet_for_long(self, view: PersonView) -> bool:
        """Whether the arms have stood still ``FINISH_AFTER`` seconds (counted from the first
        call that found them still)."""
        if self.watch.any_moving:
            self._quiet_since = None
            return False
        if self._quiet_since is None:
            self._quiet_since = view.t
        return view.t - self._quiet_since >= FINISH_AFTER

    def _unstick(self, view: PersonView) -> None:
        """Working alongside and waiting for a step of the robot's, or done with the task
        not: once the arms have stood still long enough, point at it."""
        sub, tablet = self._sub, view.tablet
        if view.hand_busy or sub.state not in ("working", "done"):
            return
        if not self._quiet_for_long(view):
            return
        if sub.state == "working" and isinstance(sub, Partner):
            waited_for = _awaited(tablet, sub.role)
            if waited_for is not None:
                self._partner, self._prompted = sub, waited_for
                prompt = Instructor(self.traits, self.rng, order=(waited_for,), homes=self._homes)
                self._start(view, "prompt", prompt, step=waited_for)
            return
        order = tuple(s for s in draw_valid_order(tablet, self.rng) if not tablet.done(s))
        if order:
            self._start(
                view, "finish", Instructor(self.traits, self.rng, order=order, homes=self._homes)
            )


def _awaited(tablet: Tablet, role: str) -> str | None:
    """The first undone step of another role that an undone step of ``role`` waits for (a
    partner taps their steps done only once the result shows, so the step they wait at may
    follow undone ones they have in fact done)."""
    for step in tablet.steps(role):
        if tablet.done(step):
            continue
        for pending in tablet.nodes[step].preconditions:
            if not tablet.done(pending) and tablet.role_of(pending) != role:
                return pending
    return None


def _to_teach(tablet: Tablet, learned: str | None) -> str | None:
    """The step to show the robot: the first ready undone step (nobody's, or the robot's) of
    the role they did not learn in; one who learned nothing shows one of the role with fewer
    steps done, the later role on a tie (the top piece's: the one a person shows first when
    nobody has shown them anything)."""
    roles = list(tablet.roles)

    def rank(index: int) -> tuple[bool, int, int]:
        role = roles[index]
        learned_here = learned is not None and tablet.role_of(learned) == role
        done = sum(tablet.done(step) for step in tablet.steps(role))
        return learned_here, done, -index

    for index in sorted(range(len(roles)), key=rank):
        for step in tablet.steps(roles[index]):
            node = tablet.nodes[step]
            ready = all(tablet.done(p) for p in node.preconditions)
            if not tablet.done(step) and ready and tablet.owner(step) in (None, "robot"):
                return step
    return None


__all__ = ["FINISH_AFTER", "PHASES", "RoleChanger"]
