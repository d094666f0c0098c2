"""Sessions: several fig5 episodes with the same person, the robot's peer thresholds fixed or
adapted between episodes from the encounters it saw (:func:`play_session`;
``docs/tolerance.md``).

A session's person keeps who they are from episode to episode: their motor traits, how
compliant and how patient they are (drawn once from the session's seed). Each episode draws
the rest afresh (the role they prefer, when they start, whether they change their mind) and
its own table. Both conditions of a comparison (fixed thresholds, learned ones) play the same
sessions: the same people, the same tables, the same seeds. What the robot learns from is
its :class:`~cobench.scenarios.tolerance_monitor.ToleranceMonitor`, which reads only what it
perceives; the person is built here, as every scenario builds its person.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from cobench.planning.tolerance import ToleranceEstimate, ToleranceParams, adapted_thresholds
from cobench.scenarios.config import ForceReading, ScenarioConfig, Variation
from cobench.scenarios.episode import Episode, motor_traits
from cobench.scenarios.people.partner import Partner, PartnerIntent
from cobench.scenarios.tolerance_monitor import ToleranceMonitor


@dataclass(frozen=True, slots=True)
class SessionPerson:
    """Who a session's person is in every episode: their motor traits (as a ``Variation``
    without the table's shifts), how compliant and how patient they are."""

    variation: Variation
    compliance: float
    patience: float

    @classmethod
    def draw(cls, rng: np.random.Generator) -> SessionPerson:
        """A person as the experiments draw them (``Variation.sample``, ``PartnerIntent``'s
        compliance U(0, 1) and patience U(1, 3) s)."""
        variation = replace(Variation.sample(rng), block_shifts=())
        return cls(variation, float(rng.uniform(0.0, 1.0)), float(rng.uniform(1.0, 3.0)))


def session_person(seed: int, session: int) -> SessionPerson:
    """The person of ``session`` in a study seeded ``seed`` (the same for every condition)."""
    return SessionPerson.draw(np.random.default_rng([seed, session, 11]))


def episode_of(
    person: SessionPerson, seed: int, session: int, episode: int, reading: ForceReading
) -> tuple[ScenarioConfig, PartnerIntent]:
    """Episode ``episode`` of a session: its config (the person's traits, a table of its
    own, ``reading``) and the partner's intent (drawn afresh, but with the person's own
    compliance and patience)."""
    rng = np.random.default_rng([seed, session, episode, 12])
    table = Variation.sample(rng).block_shifts
    variation = replace(person.variation, block_shifts=table)
    drawn = PartnerIntent.draw(rng)
    intent = replace(drawn, compliance=person.compliance, patience=person.patience)
    episode_seed = int(np.random.SeedSequence([seed, session, episode]).generate_state(1)[0])
    config = ScenarioConfig("fig5", seed=episode_seed, variation=variation, reading=reading)
    return config, intent


def play_session(
    seed: int,
    session: int,
    length: int,
    learned: bool,
    params: ToleranceParams | None = None,
) -> dict[str, Any]:
    """Play one session of ``length`` fig5 episodes with one person: with fixed thresholds
    (the defaults), or ``learned`` ones adapted before each episode from the encounters of
    the episodes before it. Returns per episode its result (``ScenarioResult.to_dict()``),
    the thresholds it was played with and the encounters the robot saw."""
    params = ToleranceParams() if params is None else params
    person = session_person(seed, session)
    estimate = ToleranceEstimate()
    episodes = []
    for k in range(length):
        adapted = adapted_thresholds(estimate, params)
        base = ForceReading()
        reading = (
            replace(
                base,
                abort_threshold=adapted.planner.abort_threshold,
                halt_threshold=adapted.planner.halt_threshold,
            )
            if learned
            else base
        )
        config, intent = episode_of(person, seed, session, k, reading)
        with tempfile.TemporaryDirectory(prefix="cobench-session-") as folder:
            traits = motor_traits(config.variation)
            # the person's own stream, apart from the one the episode gives their hand
            partner = Partner(traits, np.random.default_rng([config.seed, 14]), intent)
            episode = Episode(config, Path(folder) / "tree.taskdb", human=partner)
            try:
                monitor = ToleranceMonitor(episode, params)
                result = episode.run(after_step=monitor)
                monitor.finish()
            finally:
                episode.close()
        for _, outcome in monitor.outcomes:
            estimate = estimate.after(outcome)
        episodes.append(
            {
                "result": result.to_dict(),
                "abort_threshold": reading.abort_threshold,
                "halt_threshold": reading.halt_threshold,
                "encounters": [o.value for _, o in monitor.outcomes],
            }
        )
    return {
        "seed": seed,
        "session": session,
        "learned": learned,
        "person": {"compliance": person.compliance, "patience": person.patience},
        "episodes": episodes,
    }


__all__ = ["SessionPerson", "episode_of", "play_session", "session_person"]
