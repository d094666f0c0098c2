"""The paper's three figures as scenarios: who the human is, and what each one's goal and
metrics are (the hooks :class:`~cobench.scenarios.episode.Episode` calls)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from cobench.planning.intent import NO_GOAL
from cobench.scenarios.config import ForceReading
from cobench.scenarios.hooks import ScenarioHooks
from cobench.scenarios.intent import IntentInput, score_beliefs
from cobench.scenarios.people import HUMAN, Human
from cobench.scenarios.people.instructor import Instructor
from cobench.scenarios.people.partner import Partner
from cobench.scenarios.people.student import Student
from cobench.scenarios.robot import ROBOT
from cobench.tasks import Status, snapshot_node

if TYPE_CHECKING:
    from cobench.scenarios.episode import Episode


ARM_PROJECTION = ForceReading().estimator
"""How a person who reads the arms by their social force builds an arm's ellipse: exactly as
the robot builds the person's by default (the paper's ellipse over the last 0.75 s, its
smallest semi-axis the reach around the tracked point), from the gripper end's seen motion."""


class StudentScenario(ScenarioHooks):
    """Fig. 4: the human instructs in an order of their own, gesturing at the place of the
    step to do next; the robot, a student, learns the order. Measures how often the robot
    started the step the instructor last gestured at (``guided``)."""

    def initialize_episode(self, episode: Episode) -> Human:
        return Instructor(episode.traits, episode.person_rng)

    def metrics(self, episode: Episode, events: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        return {"guided": guided_fraction(events), "followed_intent": followed_fraction(events)}

    def learned_order(self, episode: Episode) -> tuple[str, ...]:
        return tuple(episode.robot.done_order)

    def after_step(self, episode: Episode, t: float) -> None:
        """Under the intent policy: note the instructor's true meaning beside each new belief:
        while they gesture, the step they point at; else none (a hand that rests or waits for
        the arms points at nothing)."""
        person = episode.human
        if isinstance(person, Instructor):
            note_truths(episode, lambda: _pointed_at(episode, person))

    def intent(self, episode: Episode) -> dict[str, Any]:
        return intent_calibration(episode)

    def person(self, episode: Episode) -> dict[str, Any]:
        person = episode.human
        if not isinstance(person, Instructor) or person.order is None:
            return {}
        return {"order": list(person.order)}


class PeerScenario(ScenarioHooks):
    """Fig. 5: the human, a partner already at the table with a role of their own in mind,
    builds alongside the robot."""

    def initialize_episode(self, episode: Episode) -> Human:
        projects = episode.config.variation.projects_arm
        projection = ARM_PROJECTION if projects else None
        return Partner(episode.traits, episode.person_rng, projection=projection)

    def metrics(self, episode: Episode, events: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        return {"wasted_reaches": wasted_reaches(events)}

    def after_step(self, episode: Episode, t: float) -> None:
        """Under the intent policy: note the partner's true role beside each new belief of
        the robot's (for the measurement only; the robot never sees it). A role that is not
        among the belief's goals (the person claimed it) counts as heading for none."""
        person = episode.human
        if isinstance(person, Partner):
            note_truths(episode, lambda: person.role)

    def intent(self, episode: Episode) -> dict[str, Any]:
        return intent_calibration(episode)

    def person(self, episode: Episode) -> dict[str, Any]:
        person = episode.human
        if not isinstance(person, Partner):
            return {}
        intent = person.intent
        return {
            "role": intent.role,
            "start_delay": intent.start_delay,
            "compliance": intent.compliance,
            "change_mind": intent.change_mind,
            "patience": intent.patience,
        }


class InstructorScenario(ScenarioHooks):
    """Fig. 6: the robot teaches in staged demonstrations; the human, a student, learns each
    lesson from watching and then does it on the blocks. Done, under every policy, when every
    lesson is done (the robot completes a lesson only once its result holds in the world)."""

    def initialize_episode(self, episode: Episode) -> Human:
        return Student(episode.traits, episode.person_rng)

    def goal_node(self, episode: Episode) -> str:
        return "lessons"

    def metrics(self, episode: Episode, events: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        return take_up(events)

    def person(self, episode: Episode) -> dict[str, Any]:
        person = episode.human
        if not isinstance(person, Student):
            return {}
        return {
            "min_watch": person.learner.min_watch,
            "p_learn": person.learner.p_learn,
            "approach": person.approach,
        }

    def should_terminate(self, episode: Episode, snapshot: Mapping[str, Any]) -> bool:
        return all(
            snapshot_node(snapshot, node)["status"] == Status.DONE.value for node in episode.lessons
        )


def note_truths(episode: Episode, truth: Callable[[], str | None]) -> None:
    """Under the intent policy, write the person's true goal (``truth()``, read from the
    simulated person for the measurement only) beside each belief formed since the last
    call; a goal the belief does not hold counts as :data:`NO_GOAL`."""
    cue = episode.robot_input
    if not isinstance(cue, IntentInput):
        return
    for _, belief in cue.beliefs[len(cue.truths) :]:
        goal = truth()
        cue.truths.append(goal if goal is not None and goal in belief.probabilities else NO_GOAL)


def intent_calibration(episode: Episode) -> dict[str, Any]:
    """The calibration of the intent policy's beliefs against the truths noted beside them
    (``score_beliefs``); empty under any other policy."""
    cue = episode.robot_input
    if not isinstance(cue, IntentInput):
        return {}
    beliefs = [belief for _, belief in cue.beliefs]
    return score_beliefs(list(zip(beliefs, cue.truths, strict=False)))


def _pointed_at(episode: Episode, person: Instructor) -> str | None:
    """The step the instructor points at now, None when not gesturing."""
    return person.step if person.state == "gesturing" else None


def guided_fraction(events: Sequence[Mapping[str, Any]]) -> float | None:
    """The fraction of the robot's skill starts that started the skill last gestured at."""
    last: str | None = None
    followed = started = 0
    for event in events:
        if event["type"] == "gesture" and event["agent"] == HUMAN:
            last = event["node"]
        elif event["type"] == "skill_start" and event["agent"] == ROBOT:
            started += 1
            followed += event["node"] == last
    return followed / started if started else None


def followed_fraction(events: Sequence[Mapping[str, Any]]) -> float | None:
    """The fraction of the robot's skill starts that started the step the instructor meant
    next: the first step of their own order (their ``intent`` report) not done yet."""
    order: list[str] = []
    done: set[str] = set()
    followed = started = 0
    for event in events:
        kind, agent = event["type"], event["agent"]
        if kind == "intent" and agent == HUMAN and event.get("order"):
            order = list(event["order"])
        elif kind == "skill_done" and agent == ROBOT:
            done.add(event["node"])
        elif kind == "skill_start" and agent == ROBOT:
            meant = next((step for step in order if step not in done), None)
            started += 1
            followed += event["node"] == meant
    return followed / started if started else None


def wasted_reaches(events: Sequence[Mapping[str, Any]]) -> int:
    """How many of the person's reaches (each ``intent`` report: going for a role) went for a
    role the robot held at some moment of the reach, and ended without the person claiming
    it: reaches the robot's choice made them turn away from or wait out."""
    wasted = 0
    robot_holds: set[str] = set()
    reach: tuple[str, bool] | None = None  # (role, the robot held it meanwhile)

    def finish() -> None:
        nonlocal wasted
        if reach is not None and reach[1]:
            wasted += 1

    for event in events:
        kind, agent, node = event["type"], event["agent"], event.get("node")
        if agent == ROBOT and kind in ("claim", "release") and node is not None:
            (robot_holds.add if kind == "claim" else robot_holds.discard)(node)
        if agent == HUMAN and kind == "intent" and node is not None:
            finish()
            reach = (node, node in robot_holds)
        elif agent == HUMAN and kind == "claim" and reach is not None and node == reach[0]:
            reach = None  # they got it: not wasted
        if reach is not None and reach[0] in robot_holds:
            reach = (reach[0], True)
    finish()
    return wasted


def take_up(events: Sequence[Mapping[str, Any]]) -> dict[str, float | None]:
    """Instructor mode: per lesson the robot completed, the demonstration rounds it took and
    the seconds from the lesson's start to its completion, averaged over the lessons."""
    started: dict[str, float] = {}
    rounds: list[float] = []
    times: list[float] = []
    for event in events:
        if event["agent"] != ROBOT:
            continue
        if event["type"] == "lesson":
            started.setdefault(event["node"], event["t"])
        elif event["type"] == "complete" and event["node"] in started:
            rounds.append(float(event.get("rounds", 0)))
            times.append(event["t"] - started[event["node"]])
    if not rounds:
        return {"take_up_rounds": None, "take_up_time": None}
    return {
        "take_up_rounds": sum(rounds) / len(rounds),
        "take_up_time": round(sum(times) / len(times), 4),
    }
