"""How much a person tolerates the robot in their way: an online estimate, per person, of
whether they yield or come in when the robot holds the role they reach for, and the peer's
thresholds adapted to it (``docs/tolerance.md``).

An *encounter* starts when the person's social force on the role the robot holds reaches
``approach_force`` and ends one of three ways: the robot's own separation monitor stops an
arm for the person's hand (they came in: an *intrusion*); the robot gives the role up while
they keep coming (they pressed on and the robot gave way); or the force falls below
``release_force`` without either (they turned away: a *yield*). An encounter whose role the
robot finishes meanwhile tells nothing and is dropped. The estimate is a Beta posterior over
P(yield) from the yields and the encounters they pressed on in, starting from ``prior``.

A person who yields lets the robot keep its role: the abort threshold rises towards
``abort_range[1]`` and the robot halts later. One who presses on makes the robot give way
sooner: the abort threshold falls towards ``abort_range[0]`` and it halts sooner. The prior's
mean gives the planner's defaults (0.3, -0.5), so a first meeting plays as without learning.
Both stay inside their ranges, and the safety monitor is never touched: it stops an arm for
a hand whatever the thresholds say.

Pure: :func:`follow_encounter` takes one :class:`Reading` at a time, with its explicit time,
and returns the new state; nothing reads a clock or draws at random.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace

from cobench.planning.params import PlannerParams
from cobench.validation import is_finite_real


class Outcome(enum.Enum):
    """How an encounter ended."""

    YIELD = "yield"
    """The person turned away while the robot kept its role."""
    INTRUSION = "intrusion"
    """The robot's monitor stopped an arm for the person's hand."""
    GAVE_WAY = "gave_way"
    """The robot gave its role up while the person kept coming."""


@dataclass(frozen=True, slots=True)
class ToleranceParams:
    """The model (``docs/tolerance.md``).

    Attributes:
        approach_force: the person's force on the robot's held role at which an encounter
            starts, in (0, 1].
        release_force: the force below which an encounter without an intrusion ends as a
            yield, in [0, approach_force).
        prior: Beta pseudo-counts (yields, intrusions) before anything is seen, each > 0.
        abort_range: the abort threshold for a person certain to come in, and for one
            certain to yield; within [0, 1], low <= high.
        halt_range: the halt threshold likewise, within [-1, 0]: a person who comes in makes
            the robot halt at a smaller force (the first value, closer to 0).
    """

    approach_force: float = 0.3
    release_force: float = 0.1
    prior: tuple[float, float] = (1.0, 1.0)
    abort_range: tuple[float, float] = (0.15, 0.45)
    halt_range: tuple[float, float] = (-0.3, -0.7)

    def __post_init__(self) -> None:
        if not (is_finite_real(self.approach_force) and 0 < self.approach_force <= 1):
            raise ValueError(f"approach_force must be in (0, 1], got {self.approach_force!r}")
        release = self.release_force
        if not (is_finite_real(release) and 0 <= release < self.approach_force):
            raise ValueError(
                f"release_force must be in [0, approach_force={self.approach_force}), "
                f"got {release!r}"
            )
        for name in ("prior", "abort_range", "halt_range"):
            value = getattr(self, name)
            if not isinstance(value, tuple | list) or len(value) != 2:
                raise ValueError(f"{name} must be a pair of numbers, got {value!r}")
        if not all(is_finite_real(v) and v > 0 for v in self.prior):
            raise ValueError(f"prior must be two pseudo-counts > 0, got {self.prior!r}")
        low, high = self.abort_range
        if not all(is_finite_real(v) and 0 <= v <= 1 for v in (low, high)) or low > high:
            raise ValueError(
                f"abort_range must be (low, high) within [0, 1] with low <= high, "
                f"got {self.abort_range!r}"
            )
        soon, late = self.halt_range
        if not all(is_finite_real(v) and -1 <= v <= 0 for v in (soon, late)) or late > soon:
            raise ValueError(
                f"halt_range must be (sooner, later) within [-1, 0] with later <= sooner, "
                f"got {self.halt_range!r}"
            )


@dataclass(frozen=True, slots=True)
class ToleranceEstimate:
    """What the robot has seen of one person: the encounters they yielded in, and those they
    pressed on in (came in, or kept coming until the robot gave way)."""

    yields: int = 0
    pressed: int = 0

    def __post_init__(self) -> None:
        for name in ("yields", "pressed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"{name} must be a whole number >= 0, got {value!r}")

    def after(self, outcome: Outcome) -> ToleranceEstimate:
        """The estimate once one more encounter ended with ``outcome``."""
        if not isinstance(outcome, Outcome):
            raise ValueError(f"outcome must be an Outcome, got {outcome!r}")
        if outcome is Outcome.YIELD:
            return ToleranceEstimate(self.yields + 1, self.pressed)
        return ToleranceEstimate(self.yields, self.pressed + 1)

    def p_yield(self, params: ToleranceParams) -> float:
        """The posterior mean of P(the person yields), under ``params.prior``."""
        a, b = params.prior
        return (self.yields + a) / (self.yields + self.pressed + a + b)


@dataclass(frozen=True, slots=True)
class AdaptedThresholds:
    """The peer's thresholds for one person, with what they came from.

    Attributes:
        planner: the planner's parameters with the adapted abort and halt thresholds.
        p_yield: the estimate's P(yield) they were made from.
        estimate: the counts behind it.
    """

    planner: PlannerParams
    p_yield: float
    estimate: ToleranceEstimate


def adapted_thresholds(
    estimate: ToleranceEstimate, params: ToleranceParams, base: PlannerParams | None = None
) -> AdaptedThresholds:
    """``base`` (default :class:`PlannerParams`'s) with the abort and halt thresholds placed
    in their ranges by P(yield): linear from the first value (certain to come in) to the
    second (certain to yield), to 6 decimals (so the prior's are the defaults exactly)."""
    p = estimate.p_yield(params)
    low, high = params.abort_range
    soon, late = params.halt_range
    base = PlannerParams() if base is None else base
    planner = replace(
        base,
        abort_threshold=round(low + (high - low) * p, 6),
        halt_threshold=round(soon + (late - soon) * p, 6),
    )
    return AdaptedThresholds(planner, p, estimate)


@dataclass(frozen=True, slots=True)
class Encounter:
    """An encounter over ``role`` since ``since`` (s); ``counted``: its outcome is counted
    already (an intrusion), and it lasts, telling nothing more, until the person's force
    falls below ``release_force`` or the robot holds another role."""

    role: str
    since: float
    counted: bool = False


@dataclass(frozen=True, slots=True)
class Reading:
    """What the robot perceives at one moment.

    Attributes:
        t: the time (s).
        held: the role it holds and has not finished (None: none).
        force: the person's force on ``held`` (None without one).
        stopped: whether its separation monitor has an arm stopped for the person's hand.
        left: the person's force on the role it held at the last reading, if it has given
            that role up since (not finished it); else None.
    """

    t: float
    held: str | None
    force: float | None
    stopped: bool = False
    left: float | None = None

    def __post_init__(self) -> None:
        if not is_finite_real(self.t):
            raise ValueError(f"t must be a finite number of seconds, got {self.t!r}")
        if (self.held is None) != (self.force is None):
            raise ValueError(
                f"held and force come together: got held={self.held!r}, force={self.force!r}"
            )
        for name in ("force", "left"):
            value = getattr(self, name)
            if value is not None and not (is_finite_real(value) and 0 <= value <= 1):
                raise ValueError(f"{name} must be None or a number in [0, 1], got {value!r}")


def follow_encounter(
    encounter: Encounter | None, reading: Reading, params: ToleranceParams
) -> tuple[Encounter | None, Outcome | None]:
    """The encounter under way after ``reading``, and the outcome of one that ended now.

    - A stop while the person's force on the held role is at least ``approach_force`` (or
      during an encounter) is an intrusion, counted once.
    - The robot giving its role up while the person's force on it is at least
      ``approach_force`` (or during an encounter) is ``GAVE_WAY``: the robot's planner may
      give way at the very reading the person's force crosses the approach.
    - An encounter not counted yet whose force falls below ``release_force`` is a yield.

    (A role the robot finished is not "given up": drop the encounter instead.)
    """
    held, force = reading.held, reading.force
    if encounter is not None and held != encounter.role:
        return None, None if encounter.counted else Outcome.GAVE_WAY
    left = reading.left
    if encounter is None and left is not None and left >= params.approach_force:
        return None, Outcome.GAVE_WAY
    if held is None or force is None:
        return None, None
    if encounter is None:
        if force < params.approach_force:
            return None, None
        encounter = Encounter(held, float(reading.t))
    if encounter.counted:
        return (None if force < params.release_force else encounter), None
    if reading.stopped:
        return Encounter(encounter.role, encounter.since, counted=True), Outcome.INTRUSION
    if force < params.release_force:
        return None, Outcome.YIELD
    return encounter, None


__all__ = [
    "AdaptedThresholds",
    "Encounter",
    "Outcome",
    "Reading",
    "ToleranceEstimate",
    "ToleranceParams",
    "adapted_thresholds",
    "follow_encounter",
]
