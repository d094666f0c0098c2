"""What a simulated person does, and the :class:`Human` protocol a person implements.

Each perception tick the episode gives a person a
:class:`~cobench.scenarios.people.view.PersonView` and gets back :class:`PersonActions`: at most
one hand command (a motion to play from where the hand is, which replaces the one playing, or
a point to put the hand at), tablet requests (claim, start, complete or release a task tree
node as the human agent) and reports (what the person meant and did, for the episode's log and
the evaluation; the robot never sees them). The episode checks every command before it acts on
it: a malformed one raises :class:`HumanError` naming the person and the field, and the episode
stops with that reason (``cobench.scenarios.hand_body`` checks hand commands, the episode
tablet requests and reports).

A study can plug in its own person: any object with a ``name`` and ``act(view)`` (see
``docs/people.md``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol, runtime_checkable

from cobench.scenarios.people.view import PersonView

HUMAN = "human"
"""The person's agent id on the task tree."""


class HumanError(ValueError):
    """A person's command is malformed: the message names the person and the field."""


class TabletOp(StrEnum):
    """What a person can do on the tablet."""

    CLAIM = "claim"
    START = "start"
    COMPLETE = "complete"
    RELEASE = "release"


@dataclass(frozen=True, slots=True)
class TabletRequest:
    """One tap on the tablet: ``op`` on task tree node ``node``, as the human agent."""

    op: TabletOp
    node: str


@dataclass(frozen=True, slots=True)
class HandMotion:
    """A motion for the hand, played from where it is now; it replaces any motion playing.

    Attributes:
        steps: script actions, each ``{"action": reach|pause|point|gesture|push|pick|place,
            "duration": s, "target"|"block"|"to": ...}`` (``cobench.sim.human``'s format).
        label: what the motion is for (logs).
        aim_noise: standard deviation (m) of where the hand ends up around each target.
    """

    steps: tuple[Mapping[str, Any], ...]
    label: str = "motion"
    aim_noise: float = 0.0


@dataclass(frozen=True, slots=True)
class HandTo:
    """Put the hand at ``position`` ((x, y, z), m) now: a person at the browser dragging it."""

    position: tuple[float, ...]


HandCommand = HandMotion | HandTo


@dataclass(frozen=True, slots=True)
class PersonActions:
    """A person's response to one view.

    Attributes:
        hand: a new hand command, or ``None`` to carry on with the current one.
        tablet: requests to the task tree, in order.
        reports: ``{"type": ..., "node": ..., ...}`` records of what the person meant or did
            (``intent``, ``gesture``, ``learned``, ...): the episode logs them with the time.
    """

    hand: HandCommand | None = None
    tablet: tuple[TabletRequest, ...] = ()
    reports: tuple[Mapping[str, Any], ...] = field(default=())


NOTHING = PersonActions()
"""A person who only watches this tick."""


@runtime_checkable
class Human(Protocol):
    """A simulated person at the table.

    ``act`` is called every perception tick with what the person perceives and returns what
    they do. It must not reach for anything but the view (no robot, no planner, no skills):
    the episode builds the view from the world and the tablet only.
    """

    name: str

    def act(self, view: PersonView) -> PersonActions: ...


def checked_request(human: str, request: object) -> TabletRequest:
    """``request`` if it is a :class:`TabletRequest` with a known op, else :class:`HumanError`."""
    if not isinstance(request, TabletRequest) or not isinstance(request.node, str):
        raise HumanError(
            f"human {human!r}: tablet requests must be TabletRequest(op, node), got {request!r}"
        )
    try:
        TabletOp(request.op)
    except ValueError:
        raise HumanError(
            f"human {human!r}: tablet op must be one of {[op.value for op in TabletOp]}, "
            f"got {request.op!r}"
        ) from None
    return request
