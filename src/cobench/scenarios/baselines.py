"""What the robot's planner is given each tick under each :class:`Policy`: the force it reads,
or the cue it is told instead.

The paper's planner reads the person's social force. Each baseline changes one thing
(``docs/evaluation.md``): the proximity baseline reads a force made of the hand's current
distance alone; the oracle is told what the person truly intends (read from the simulated
person's own state: the one place the robot is let into the person's mind, as an upper
bound); the fixed-order baseline tells itself the next step of a fixed order; the random one
reads no force (student and peer) or noise (instructor). The planner and the executive are the
same for all of them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from cobench.planning import ForceFn, Mode, other_agents_force
from cobench.runtime.executive import zero_force
from cobench.scenarios.config import Policy, ScenarioConfig
from cobench.scenarios.intent import IntentInput
from cobench.scenarios.people import Human
from cobench.scenarios.people.instructor import Instructor
from cobench.scenarios.people.partner import Partner
from cobench.scenarios.people.student import Student
from cobench.scenarios.robot import CUE_PERIOD, ROBOT
from cobench.skills.model import stage_count
from cobench.socialforce import ProximityForce
from cobench.tasks import Status, snapshot_node

if TYPE_CHECKING:
    from cobench.scenarios.episode import Episode

Told = Mapping[str, float]
RobotInput = Callable[[float], tuple[ForceFn, Told | None]]
"""The robot's input at time ``t``: the force its planner reads and what it is told instead
(``None``: nothing, it reads the force)."""

LEARNED_STATES = ("learned", "about_to", "doing")
"""A fig6 student in one of these states has learned the lesson they are on."""


def runs_on_its_own(config: ScenarioConfig) -> bool:
    """Whether the robot's input needs nothing but the bus (the social force, or none), so it
    can run as its own node in a distributed run; the others are worked out from the
    episode's own state."""
    if config.policy is Policy.RANDOM:
        return config.mode is not Mode.INSTRUCTOR
    return config.policy in (Policy.SOCIAL, Policy.FULL_DEMO, Policy.NO_DEMO)


def robot_input(episode: Episode) -> RobotInput:
    """The robot's input for ``episode``'s policy (see the module's docstring)."""
    config = episode.config
    policy = config.policy
    if policy is Policy.PROXIMITY:
        return _proximity(episode, config.reading.ellipse_floor)
    if policy is Policy.INTENT:
        return IntentInput(episode)
    if policy is Policy.ORACLE:
        return _made(_oracle(episode))
    if policy is Policy.FIXED_ORDER:
        made = _shown_in_full(episode) if config.mode is Mode.INSTRUCTOR else _fixed_order(episode)
        return _made(made)
    if policy is Policy.RANDOM:
        if config.mode is Mode.INSTRUCTOR:
            return _made(_noise(episode))
        return lambda t: (zero_force, None)
    field = episode.field
    return lambda t: (other_agents_force(field, ROBOT, now=t), None)


def _made(cue: Callable[[float], Told]) -> RobotInput:
    """A made cue, worked out every ``CUE_PERIOD`` (no force read)."""
    last: list[tuple[float, Told]] = []

    def made(t: float) -> tuple[ForceFn, Told | None]:
        if not last or t - last[0][0] >= CUE_PERIOD - 1e-9:
            last[:] = [(t, cue(t))]
        return zero_force, last[0][1]

    return made


def _proximity(episode: Episode, radius: float) -> RobotInput:
    def proximity(t: float) -> tuple[ForceFn, Told | None]:
        sample = episode.last_sample
        if sample is None:
            return zero_force, None
        return ProximityForce(sample[1][:2], radius), None

    return proximity


def _undone(episode: Episode) -> list[str]:
    """The task's skill nodes not done yet, in tree order."""
    snapshot = episode.snapshot()
    return [node for node in episode.plans if _status(snapshot, node) is not Status.DONE]


def _status(snapshot: Mapping[str, Any], node: str) -> Status:
    return Status(snapshot_node(snapshot, node)["status"])


def _fixed_order(episode: Episode) -> Callable[[float], Told]:
    """The first step of the task's own order (tree order) that is not done and whose role
    no other agent holds."""

    def cue(t: float) -> Told:
        snapshot = episode.snapshot()
        for node, plan in episode.plans.items():
            if _status(snapshot, node) is Status.DONE:
                continue
            owner = snapshot_node(snapshot, plan.role).get("owner")
            if owner in (None, ROBOT):
                return {node: 1.0}
        return {}

    return cue


def _current_lesson(episode: Episode) -> str | None:
    snapshot = episode.snapshot()
    return next(
        (node for node in episode.lessons if _status(snapshot, node) is not Status.DONE), None
    )


def _shown_in_full(episode: Episode) -> Callable[[float], Told]:
    """Instructor: the lesson counts as taken up once its whole skill has been shown since
    it last was not (the robot's own demonstration events: the robot knows what it did)."""
    shown: set[str] = set()
    seen = [0]

    def cue(t: float) -> Told:
        events = episode.events
        for event in events[seen[0] :]:
            node = event.get("node")
            if event["agent"] != ROBOT or node not in episode.plans:
                continue
            if event["type"] == "not_taken_up":
                shown.discard(node)
            elif event["type"] == "stage_done" and event.get("round", 0) >= stage_count(
                episode.plans[node].skill
            ):
                shown.add(node)
        seen[0] = len(events)
        lesson = _current_lesson(episode)
        return {} if lesson is None else {lesson: 1.0 if lesson in shown else 0.0}

    return cue


def _noise(episode: Episode) -> Callable[[float], Told]:
    """Instructor: the trigger read from noise, U(0, 1) on every lesson at every decision."""
    rng = np.random.default_rng([episode.config.seed, 3])

    def cue(t: float) -> Told:
        return {node: float(rng.random()) for node in episode.lessons}

    return cue


def _oracle(episode: Episode) -> Callable[[float], Told]:
    """What the scenario's own simulated person truly intends, as the force on it."""
    person = episode.human
    if isinstance(person, Instructor):
        return lambda t: {} if person.step is None else {person.step: 1.0}
    if isinstance(person, Partner):
        return lambda t: {
            node: 1.0 for node in _undone(episode) if _role(episode, node) == person.role
        }
    if isinstance(person, Student):

        def learned(t: float) -> Told:
            lesson = _current_lesson(episode)
            if lesson is None:
                return {}
            knows = person.lesson == lesson and person.state in LEARNED_STATES
            return {lesson: 1.0 if knows else 0.0}

        return learned
    raise ValueError(
        f"the oracle baseline reads the scenario's own simulated person (an instructor, a "
        f"partner or a student), not {_name(person)}"
    )


def _role(episode: Episode, node: str) -> str:
    return episode.plans[node].role


def _name(person: Human) -> str:
    return f"{type(person).__name__} {person.name!r}"
