"""The paper's three figures as scenarios: who the human is, and what each one's goal and
metrics are (the hooks :class:`~cobench.scenarios.episode.Episode` calls)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from cobench.scenarios.config import Policy
from cobench.scenarios.hooks import ScenarioHooks
from cobench.scenarios.people import HUMAN, Human
from cobench.scenarios.people.instructor import Instructor
from cobench.scenarios.people.partner import Partner
from cobench.scenarios.people.student import Student
from cobench.scenarios.robot import ROBOT
from cobench.tasks import Status, snapshot_node

if TYPE_CHECKING:
    from cobench.scenarios.episode import Episode


class StudentScenario(ScenarioHooks):
    """Fig. 4: the human instructs in an order of their own, gesturing at the place of the
    step to do next; the robot, a student, learns the order. Measures how often the robot
    started the step the instructor last gestured at (``guided``)."""

    def initialize_episode(self, episode: Episode) -> Human:
        return Instructor(episode.traits, episode.person_rng)

    def metrics(self, episode: Episode, events: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        return {"guided": guided_fraction(events)}

    def learned_order(self, episode: Episode) -> tuple[str, ...]:
        return tuple(episode.robot.done_order)


class PeerScenario(ScenarioHooks):
    """Fig. 5: the human, a partner already at the table with a role of their own in mind,
    builds alongside the robot."""

    def initialize_episode(self, episode: Episode) -> Human:
        return Partner(episode.traits, episode.person_rng)


class InstructorScenario(ScenarioHooks):
    """Fig. 6: the robot teaches in staged demonstrations; the human, a student, learns each
    lesson from watching and then does it on the blocks. Done when every lesson is done (the
    robot completes a lesson only once its result holds in the world; under the random
    baseline, which does not teach, when the structure stands as in the other scenarios)."""

    def initialize_episode(self, episode: Episode) -> Human:
        return Student(episode.traits, episode.person_rng)

    def goal_node(self, episode: Episode) -> str:
        return "lessons"

    def should_terminate(self, episode: Episode, snapshot: Mapping[str, Any]) -> bool:
        if episode.config.policy is Policy.RANDOM:
            return super().should_terminate(episode, snapshot)
        return all(
            snapshot_node(snapshot, node)["status"] == Status.DONE.value for node in episode.lessons
        )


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
