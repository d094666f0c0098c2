"""The planner's vocabulary: the three behaviours (paper §IV-1..3) and the actions it decides."""

from __future__ import annotations

from enum import StrEnum


class Mode(StrEnum):
    """How the planner treats the other agents' social force (docs/design.md §5)."""

    STUDENT = "student"
    """Force attracts: do the role the instructor points at, and only when pointed at strongly
    enough (``min_force``); desirability is ``+force``."""

    PEER = "peer"
    """Force repels: take the least contested role, abort for a clearly freer one, halt while
    the held role is crowded and nothing else is free; desirability is ``-force``."""

    INSTRUCTOR = "instructor"
    """Force triggers: demonstrate skills in the preferred order until the student's force on
    the lesson's goal passes ``trigger_threshold``."""


class Action(StrEnum):
    """What the planner asks its executive to do next.

    Requests to the task tree follow from the action: ``CLAIM`` without a skill claims the
    role; ``CLAIM`` with a skill starts (runs) that skill of the held role; ``ABORT`` releases
    the held role and claims ``role``; ``COMPLETE`` reports the lesson skill as taken up.
    """

    WAIT = "wait"
    """Do nothing this cycle: no cue strong enough, no role to take, preconditions pending or
    the task is complete."""

    CLAIM = "claim"
    """Claim ``role`` (``skill`` is ``None``), or, when ``role`` is already held, start its
    next skill ``skill``."""

    CONTINUE = "continue"
    """Keep executing the held role's current skill."""

    ABORT = "abort"
    """Stop, release the held role and claim ``role`` instead (the role to switch to)."""

    HALT = "halt"
    """Pause execution of the held role (or stay paused): it is crowded and no role is free."""

    RESUME = "resume"
    """Continue a halted role: its desirability is back at or above ``halt_threshold``."""

    TEACH = "teach"
    """Demonstrate ``skill`` in stages (docs/design.md §4, instructor staging)."""

    COMPLETE = "complete"
    """The student took up the lesson ``skill``: mark it done; the next lesson follows."""
