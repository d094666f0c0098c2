"""What makes one scenario different from another: its hooks, which the
:class:`~cobench.scenarios.episode.Episode` calls in a fixed order.

The Episode owns the loop (the physics step, the clock, the hand samples, the robot's tick and
the bookkeeping every scenario shares); a scenario says who the human is, what they do each
tick, when the episode's goal is reached and what it measures beyond the common metrics. This
is dm_control's Environment/Task split. Each control tick the Episode:

1. steps the physics and stamps the time ``t`` (and tells the clock's observers);
2. calls :meth:`ScenarioHooks.before_step`: the person takes in what they see (the world and
   the tablet, never the robot's internals) and acts;
3. samples the hand, measures separations and conflicts, and ticks the robot's executive once
   ``t`` reaches the scenario's ``robot_start``;
4. counts intrusions and idle time, then calls :meth:`ScenarioHooks.after_step`;
5. every 0.1 s, asks :meth:`ScenarioHooks.should_terminate` whether the goal is reached.

:meth:`ScenarioHooks.initialize_episode` builds the person when the episode starts;
:meth:`ScenarioHooks.metrics` adds the scenario's own numbers to the result.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from cobench.scenarios.people import Human
from cobench.scenarios.registry import ScenarioSpec
from cobench.scene import predicates
from cobench.tasks import Status

if TYPE_CHECKING:
    from cobench.scenarios.episode import Episode


class ScenarioHooks:
    """The default scenario: a task to build, done when the structure stands and the tree's
    root is done. Subclasses choose the human and may add goals and metrics."""

    def __init__(self, spec: ScenarioSpec) -> None:
        self.spec = spec

    def initialize_episode(self, episode: Episode) -> Human:
        """The episode's simulated person (called once, at the start), drawn from the
        episode's ``person_rng`` and moving as its ``traits`` say."""
        raise NotImplementedError(f"scenario {self.spec.name} has no simulated person")

    def before_step(self, episode: Episode, t: float) -> None:
        """Each tick, after the physics: the person sees and acts."""
        episode.let_person_act(t)

    def after_step(self, episode: Episode, t: float) -> None:
        """Each tick, after the robot and the bookkeeping (nothing by default)."""

    def goal_node(self, episode: Episode) -> str:
        """The node the ``complete`` event names: the task's root."""
        return str(episode.definition.root.id)

    def should_terminate(self, episode: Episode, snapshot: Mapping[str, Any]) -> bool:
        """Whether the goal is reached, given the task tree's ``snapshot`` now."""
        root_done = snapshot["root"]["status"] == Status.DONE.value
        return root_done and predicates.construction_done(episode.bench.state())

    def metrics(self, episode: Episode, events: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        """The scenario's own numbers for :class:`~cobench.scenarios.config.EpisodeMetrics`
        (its ``guided`` field, say); none by default."""
        return {}

    def person(self, episode: Episode) -> dict[str, Any]:
        """What the scenario's simulated person was drawn as, for analyses by kind of person
        (nothing by default)."""
        return {}

    def intent(self, episode: Episode) -> dict[str, Any]:
        """How well the robot's inferred intent matched the person's true one (under the
        intent policy; nothing by default)."""
        return {}

    def roles(self, episode: Episode) -> dict[str, Any]:
        """Under the roles policy, the robot's mode switches and the cues it saw; nothing
        otherwise."""
        monitor = episode.role_monitor
        return {} if monitor is None else monitor.summary()

    def learned_order(self, episode: Episode) -> tuple[str, ...]:
        """What the robot learned to prefer (a student's order); nothing by default."""
        return ()
