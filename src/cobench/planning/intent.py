"""Which place a person is heading for: a Bayesian filter over goals from their hand's motion
and social force.

The hypotheses are the candidate goals (e.g. the task's roles, each with the points where its
unfinished skills work) and :data:`NO_GOAL` (the person is not heading for any of them).
Each update multiplies the belief by the likelihood of what the hand did over ``dt`` under
each goal and lets the belief drift towards uniform at the switching rate, a discrete-time
hidden Markov model (``docs/intent.md`` gives the model and its parameters):

- the **social force** ``F_g`` the person's ellipse exerts on goal ``g`` (the largest over its
  points, in [0, 1]): a hand whose recent motion projects onto a place says it is going there;
- the **approach speed** ``a_g`` (m/s): the hand's velocity along the direction to the nearest
  point of ``g`` (negative when it moves away);
- :data:`NO_GOAL` is scored as a goal with force ``params.idle_force`` and no approach, so a
  still hand or one that goes nowhere in particular keeps the belief there.

The log-likelihood of goal ``g`` over ``dt`` is ``dt * (force_gain * F_g + approach_gain *
a_g)``; the switch is ``(1 - rate * dt) * belief + rate * dt * uniform`` with ``rate =
params.switch_rate``. Everything is a pure function of its arguments: no clock, no randomness.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.planning.taskview import TaskView
from cobench.validation import is_finite_real

FloatArray = NDArray[np.float64]

NO_GOAL = "none"
"""The hypothesis that the person is heading for none of the goals."""


@dataclass(frozen=True, slots=True)
class IntentParams:
    """The filter's model (``docs/intent.md``).

    Attributes:
        force_gain: log-likelihood per second per unit of social force on a goal (1/s).
        approach_gain: log-likelihood per second per m/s of approach towards a goal (s/m/s).
        idle_force: the force the no-goal hypothesis is scored with, in [0, 1): a goal must
            feel more than this to gain on "none".
        switch_rate: how often a person changes their mind (1/s): the belief's drift towards
            uniform, which bounds how sure it gets and how fast it follows a change.
    """

    force_gain: float = 8.0
    approach_gain: float = 20.0
    idle_force: float = 0.2
    switch_rate: float = 0.5

    def __post_init__(self) -> None:
        for name in ("force_gain", "approach_gain", "switch_rate"):
            value = getattr(self, name)
            if not (is_finite_real(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not (is_finite_real(self.idle_force) and 0 <= self.idle_force < 1):
            raise ValueError(f"idle_force must be a number in [0, 1), got {self.idle_force!r}")


@dataclass(frozen=True, slots=True)
class GoalEvidence:
    """What the hand did towards one goal over the last update.

    Attributes:
        force: the person's social force on the goal (the largest over its points), [0, 1].
        approach: the hand's speed towards the goal's nearest point (m/s; < 0: away).
    """

    force: float
    approach: float

    def __post_init__(self) -> None:
        if not (is_finite_real(self.force) and 0 <= self.force <= 1):
            raise ValueError(f"force must be a number in [0, 1], got {self.force!r}")
        if not is_finite_real(self.approach):
            raise ValueError(f"approach must be a finite number (m/s), got {self.approach!r}")


@dataclass(frozen=True, slots=True)
class IntentBelief:
    """P(goal | the hand's history), with the parts of the last update.

    Attributes:
        probabilities: hypothesis -> probability (the goals and :data:`NO_GOAL`; sums to 1).
        log_likelihoods: hypothesis -> the last update's log-likelihood (0 before any).
    """

    probabilities: Mapping[str, float]
    log_likelihoods: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "probabilities", MappingProxyType(dict(self.probabilities)))
        object.__setattr__(self, "log_likelihoods", MappingProxyType(dict(self.log_likelihoods)))

    @classmethod
    def uniform(cls, goals: tuple[str, ...] | list[str]) -> IntentBelief:
        """Every goal and :data:`NO_GOAL` equally likely."""
        names = _hypotheses(goals)
        return cls({name: 1.0 / len(names) for name in names})

    def of(self, goal: str) -> float:
        """P(``goal``); 0 for a goal the belief does not hold."""
        return self.probabilities.get(goal, 0.0)

    @property
    def most_likely(self) -> str:
        """The hypothesis with the largest probability (the first of equals, in order)."""
        return max(self.probabilities, key=lambda name: self.probabilities[name])


def update_belief(
    belief: IntentBelief,
    evidence: Mapping[str, GoalEvidence],
    dt: float,
    params: IntentParams | None = None,
) -> IntentBelief:
    """The belief after ``dt`` s in which the hand showed ``evidence`` (goal -> evidence),
    under ``params`` (default: :class:`IntentParams`'s).

    The goals are ``evidence``'s keys: a goal the belief does not hold yet enters with the
    mass a switch would give it; one that is no longer in ``evidence`` (done, or taken by
    someone else) leaves and the rest is renormalised.
    """
    if not (is_finite_real(dt) and dt >= 0):
        raise ValueError(f"dt must be a finite number of seconds >= 0, got {dt!r}")
    params = IntentParams() if params is None else params
    for goal, item in evidence.items():
        if not isinstance(goal, str) or not goal or goal == NO_GOAL:
            raise ValueError(f"goals are non-empty strings other than {NO_GOAL!r}, got {goal!r}")
        if not isinstance(item, GoalEvidence):
            raise ValueError(f"evidence of {goal!r} must be a GoalEvidence, got {item!r}")
    names = _hypotheses(list(evidence))
    count = len(names)
    held = np.array([belief.probabilities.get(name, 0.0) for name in names])
    if held.sum() <= 0:
        held = np.full(count, 1.0 / count)
    held = held / held.sum()
    switch = min(1.0, params.switch_rate * dt)
    prior = (1.0 - switch) * held + switch / count
    idle = GoalEvidence(params.idle_force, 0.0)
    logs = np.array(
        [
            dt * (params.force_gain * seen.force + params.approach_gain * seen.approach)
            for seen in (evidence.get(name, idle) for name in names)
        ]
    )
    weights = np.log(np.maximum(prior, 1e-300)) + logs
    weights = np.exp(weights - weights.max())
    posterior = weights / weights.sum()
    return IntentBelief(
        dict(zip(names, posterior.tolist(), strict=True)),
        dict(zip(names, logs.tolist(), strict=True)),
    )


def goal_evidence(
    hand: ArrayLike,
    velocity: ArrayLike,
    points: ArrayLike,
    force: float,
) -> GoalEvidence:
    """The evidence for one goal: ``force`` as given, and the approach speed of a hand at
    ``hand`` moving at ``velocity`` (table plane, m and m/s) towards the nearest of the goal's
    ``points`` (K, 2); no approach when the hand is on a point already."""
    position = np.asarray(hand, dtype=np.float64)[:2]
    moving = np.asarray(velocity, dtype=np.float64)[:2]
    places = np.atleast_2d(np.asarray(points, dtype=np.float64))[:, :2]
    if places.size == 0:
        raise ValueError("a goal needs at least one point")
    offsets = places - position
    distances = np.sqrt((offsets * offsets).sum(axis=1))
    nearest = int(np.argmin(distances))
    if distances[nearest] <= 1e-9:
        return GoalEvidence(float(force), 0.0)
    direction = offsets[nearest] / distances[nearest]
    return GoalEvidence(float(force), float(moving.dot(direction)))


def brier_score(belief: IntentBelief, truth: str) -> float:
    """``sum_h (P(h) - [h == truth])^2`` over the belief's hypotheses (0: certain and
    right; 2: certain and wrong)."""
    if truth not in belief.probabilities:
        raise ValueError(
            f"truth {truth!r} is not a hypothesis of the belief {list(belief.probabilities)}"
        )
    return float(
        sum((p - (1.0 if name == truth else 0.0)) ** 2 for name, p in belief.probabilities.items())
    )


class IntentTracker:
    """One person's belief followed over time: the hand samples a sensor delivers and the
    person's force on each goal in, a new :class:`IntentBelief` out every ``period`` seconds.

    What the robot's planner, a planner node and a page's bars all share: the velocity comes
    from the last two samples (a sample no newer than the last is ignored), and an update is
    made at most every ``period`` s of the time given (explicit; no clock is read). Nothing
    but the arguments is read, so a replay of the same inputs gives the same beliefs.
    """

    def __init__(self, params: IntentParams | None = None, period: float = 0.05) -> None:
        if not (is_finite_real(period) and period > 0):
            raise ValueError(f"period must be a finite number of seconds > 0, got {period!r}")
        self.params = IntentParams() if params is None else params
        self.period = float(period)
        self.belief: IntentBelief | None = None
        """The latest belief (None before the first update)."""
        self.at: float | None = None
        """When the latest update was due (s)."""
        self._sample: tuple[float, FloatArray] | None = None
        self._velocity = np.zeros(2)

    def due(self, t: float) -> bool:
        """Whether an update at ``t`` is due (the first one always is)."""
        return self.at is None or t - self.at >= self.period - 1e-9

    def update(
        self,
        t: float,
        sample: tuple[float, ArrayLike] | None,
        goals: Mapping[str, ArrayLike],
        force: Callable[[FloatArray], ArrayLike],
    ) -> IntentBelief | None:
        """The belief at ``t`` given the newest hand ``sample`` (stamp, position; one no newer
        than the last counts as that last one), the
        ``goals`` (name -> (K, 2) points where it works) and the person's ``force`` (points
        -> values in [0, 1]); None (and nothing changes but the time) without a sample or a
        goal. Call it when :meth:`due`; an earlier call still updates over the shorter time."""
        if not is_finite_real(t):
            raise ValueError(f"t must be a finite number of seconds, got {t!r}")
        dt = 0.0 if self.at is None else max(0.0, t - self.at)
        if sample is None or not goals:
            self.at = float(t)
            return None
        stamp, position = _checked_sample(sample)
        hand, velocity, kept = self._tracked(stamp, position)
        evidence = {}
        for name, points in goals.items():
            places = np.atleast_2d(np.asarray(points, dtype=np.float64))[:, :2]
            value = float(np.max(np.clip(np.asarray(force(places), dtype=np.float64), 0, 1)))
            evidence[name] = goal_evidence(hand, velocity, places, value)
        belief = self.belief or IntentBelief.uniform(list(goals))
        updated = update_belief(belief, evidence, dt, self.params)  # raises before any change
        self.at, self.belief = float(t), updated
        self._sample, self._velocity = kept, velocity
        return updated

    def _tracked(
        self, stamp: float, position: FloatArray
    ) -> tuple[FloatArray, FloatArray, tuple[float, FloatArray] | None]:
        """Where the hand is (table plane), its velocity, and the sample to keep: the new one,
        unless it is no newer than the last one (a late one counts as that last one)."""
        previous = self._sample
        if previous is not None and stamp <= previous[0]:
            return previous[1][:2], self._velocity, previous
        velocity = self._velocity
        if previous is not None:
            velocity = (position[:2] - previous[1][:2]) / (stamp - previous[0])
        return position[:2], velocity, (stamp, position)


def _checked_sample(sample: tuple[float, ArrayLike]) -> tuple[float, FloatArray]:
    """``sample`` as (stamp, position), or ``ValueError`` naming what is wrong with it."""
    try:
        stamp, raw = sample
        position = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"a hand sample is (stamp, position), got {sample!r}") from None
    if not is_finite_real(stamp) or position.ndim != 1 or position.size < 2:
        raise ValueError(
            f"a hand sample is (finite stamp, position of 2 or 3 values), got {sample!r}"
        )
    if not np.all(np.isfinite(position)):
        raise ValueError(f"a hand sample's position must be finite, got {position.tolist()}")
    return float(stamp), position


def ready_next_steps(view: TaskView, agent: str) -> tuple[str, ...]:
    """The steps an instructor could mean now, for a student ``agent``: the next unfinished
    step of each role nobody but the agent holds, when its preconditions are done (each its
    own hypothesis, so a role's finished step passes nothing on to the next)."""
    steps: list[str] = []
    for role in view.roles:
        if role.done or not role.owners <= {agent}:
            continue
        following = role.next_skills(1)
        if following and view.ready(following[0]):
            steps.append(following[0].id)
    return tuple(steps)


def belief_message(t: float, agent: str, belief: IntentBelief) -> dict[str, object]:
    """``belief`` as the bus carries it: ``{"t", "agent", "probabilities", "most_likely"}``
    (probabilities rounded to 4 places; ``none`` is :data:`NO_GOAL`)."""
    return {
        "t": float(t),
        "agent": agent,
        "probabilities": {name: round(p, 4) for name, p in belief.probabilities.items()},
        "most_likely": belief.most_likely,
    }


def _hypotheses(goals: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    names = tuple(dict.fromkeys(goals))
    if NO_GOAL in names:
        raise ValueError(f"{NO_GOAL!r} is the no-goal hypothesis, not a goal's name")
    return (*names, NO_GOAL)
