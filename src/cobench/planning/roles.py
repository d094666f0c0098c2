"""Which role a person takes at the table, and the robot's mode that answers it: a cue read
from what the robot perceives, a Bayesian filter over the person's role, and a switch with
hysteresis.

The paper (§V) asks the robot to "determine whether an agent is looking to occupy a
student, peer, or instructor role". Here the person's role is a hidden state with three
values (:class:`PersonRole`), each answered by one robot mode (:data:`ANSWER`): a person who
instructs gets a student robot, a partner a peer, a student an instructor.

Every cue period the robot reads one :class:`Cue` from what it perceives (:func:`read_cue`):

- ``WORKING``: the task tree shows the person holding a role they have not finished;
- ``POINTING``: they hold none and their hand sweeps back and forth over a small span near
  where a step works (a gesture: "that one"), or their social force is strong on such a
  step; the steps that count are those that could start now (their preconditions done)
  that nobody has taken, and those a student robot took at their pointing (a partner going
  for a step takes it on the tablet; a student doing a lesson, pushing to and fro, does the
  one the robot holds);
- ``WATCHING``: they hold none, their hand is still and clear of every place a step works,
  and an arm of the robot is moving (they watch it work or demonstrate);
- ``WAITING``: the same, with the arms still too (nobody does anything: they wait for it);
- ``OTHER``: anything else (reaching, carrying, pushing without a role), and a still hand of
  a person who has finished a role of their own (a partner whose part is done rests).

The filter (:func:`update_belief`) is a discrete-time hidden Markov model: the belief drifts
towards uniform at the rate a person changes role (``1 / role_time``), then is multiplied by
the cue's relative likelihood under each role, tempered by ``dt / evidence_time`` because
cues a few milliseconds apart are not independent evidence. :class:`ModeSwitcher` turns the
belief into a mode with hysteresis: it switches to the mode answering a role only when that role's
probability has stayed at or above ``enter`` for ``dwell`` seconds, and never within
``min_hold`` seconds of the last switch. A mode told (the tablet's) pins the mode until the
tablet hands it back to inference. ``docs/roles.md`` gives the model and its numbers.

Everything here is pure: explicit time, no randomness, no simulator.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobench.planning.modes import Mode
from cobench.validation import is_finite_real

FloatArray = NDArray[np.float64]


class PersonRole(StrEnum):
    """The role a person takes towards the robot."""

    INSTRUCTOR = "instructor"
    """They lead: gesture at the step the robot should do next."""

    PARTNER = "partner"
    """They work alongside: take a role of their own and do it."""

    STUDENT = "student"
    """They learn: watch the robot show a step, then do it."""


ANSWER: Mapping[PersonRole, Mode] = MappingProxyType(
    {
        PersonRole.INSTRUCTOR: Mode.STUDENT,
        PersonRole.PARTNER: Mode.PEER,
        PersonRole.STUDENT: Mode.INSTRUCTOR,
    }
)
"""The robot's mode that answers each role of the person."""


def role_answered_by(mode: Mode) -> PersonRole:
    """The person's role that the robot's ``mode`` answers."""
    try:
        chosen = Mode(mode)
    except ValueError:
        raise ValueError(f"mode must be one of {[m.value for m in Mode]}, got {mode!r}") from None
    return next(role for role, answer in ANSWER.items() if answer is chosen)


class Cue(StrEnum):
    """What the robot sees the person do over one cue period (see the module doc)."""

    WORKING = "working"
    POINTING = "pointing"
    WATCHING = "watching"
    WAITING = "waiting"
    OTHER = "other"


@dataclass(frozen=True, slots=True)
class CueParams:
    """How a cue is read from the hand's recent positions.

    Attributes:
        window: seconds of hand positions a sweep is looked for in.
        bin: the positions are averaged over bins of this many seconds first (the sensor's
            noise averages out; a hand sweeping through a place turns back every second or so).
        min_stroke: a bin-to-bin move along the sweep's axis shorter than this (m) is no
            stroke (noise, or a hand that hardly moves).
        min_reversals: a sweep turns back at least this often within the window.
        max_span: a sweep stays within this span (m) along its axis: a longer one is a reach.
        still_speed: a hand slower than this (m/s, over the window) is still.
        clear: a still hand this far (m) or more from every place a step works is idle,
            nearer it is at work there.
        point_force: a social force this strong on a step that counts points at it.
        point_near: a sweep whose centre is this close (m) to where such a step works points
            at it.
    """

    window: float = 2.0
    bin: float = 0.2
    min_stroke: float = 0.008
    min_reversals: int = 2
    max_span: float = 0.2
    still_speed: float = 0.04
    clear: float = 0.12
    point_force: float = 0.3
    point_near: float = 0.15

    def __post_init__(self) -> None:
        for name in (
            "window",
            "bin",
            "min_stroke",
            "max_span",
            "still_speed",
            "clear",
            "point_force",
            "point_near",
        ):
            value = getattr(self, name)
            if not (is_finite_real(value) and value > 0):
                raise ValueError(f"CueParams.{name} must be a number > 0, got {value!r}")
        if self.bin * 3 > self.window:
            raise ValueError(
                f"CueParams.window must hold at least 3 bins, got window {self.window!r} "
                f"and bin {self.bin!r}"
            )
        reversals = self.min_reversals
        if isinstance(reversals, bool) or not isinstance(reversals, int) or reversals < 1:
            raise ValueError(f"CueParams.min_reversals must be an int >= 1, got {reversals!r}")


@dataclass(frozen=True, slots=True)
class CueReading:
    """A cue with the parts it was read from.

    Attributes:
        cue: what the person did.
        holds_role: whether the task tree showed them holding an unfinished role.
        finished_role: whether it showed a role they finished.
        reversals: how often the hand's binned motion turned back along its main axis.
        span: the binned positions' extent along that axis (m).
        speed: the hand's mean speed over the window (m/s; 0 with too few positions).
        clearance: the hand's distance to the nearest place a step works (m; inf: none).
        offered_force: the person's strongest social force on a step nobody has taken.
        arms_moving: whether an arm of the robot was moving.
    """

    cue: Cue
    holds_role: bool
    finished_role: bool
    reversals: int
    span: float
    speed: float
    clearance: float
    offered_force: float
    arms_moving: bool


def read_cue(
    t: float,
    times: ArrayLike,
    positions: ArrayLike,
    *,
    holds_role: bool,
    finished_role: bool = False,
    places: ArrayLike | None,
    offered: ArrayLike | None = None,
    offered_force: float = 0.0,
    arms_moving: bool,
    params: CueParams | None = None,
) -> CueReading:
    """The cue at ``t`` from the hand positions the robot received (``times`` (N,), ascending;
    ``positions`` (N, 2) in the table plane; only those within ``params.window`` before
    ``t`` count), whether the person holds a role (and whether they finished one), where the
    unfinished steps work (``places`` (K, 2), or ``None``), where the steps a pointing hand
    may point at work (``offered``, the same way) and the person's strongest social force on
    them (``offered_force``), and whether an arm moves.
    ``ValueError`` on malformed input."""
    params = CueParams() if params is None else params
    if not is_finite_real(t):
        raise ValueError(f"t must be a finite number of seconds, got {t!r}")
    stamps = np.asarray(times, dtype=np.float64).reshape(-1)
    points = np.asarray(positions, dtype=np.float64)
    if points.size == 0 and len(stamps) == 0:
        points = points.reshape(0, 2)
    if points.ndim != 2 or points.shape[1] != 2 or len(points) != len(stamps):
        raise ValueError(
            f"positions must be (N, 2) beside times (N,), got {points.shape} and {stamps.shape}"
        )
    if not (np.all(np.isfinite(stamps)) and np.all(np.isfinite(points))):
        raise ValueError("times and positions must be finite")
    if len(stamps) > 1 and np.any(np.diff(stamps) < 0):
        raise ValueError("times must be ascending")
    if not (is_finite_real(offered_force) and 0 <= offered_force <= 1):
        raise ValueError(f"offered_force must be a number in [0, 1], got {offered_force!r}")
    targets, free = _points("places", places), _points("offered", offered)
    recent = (stamps >= t - params.window) & (stamps <= t)
    stamps, points = stamps[recent], points[recent]
    reversals, span = _sweep(stamps, points, params)
    speed = _mean_speed(stamps, points)
    clearance = _distance(points, targets)
    sweeping = (
        reversals >= params.min_reversals
        and span <= params.max_span
        and _distance(points.mean(axis=0, keepdims=True), free) <= params.point_near
    )
    if holds_role:
        cue = Cue.WORKING
    elif sweeping or offered_force >= params.point_force:
        cue = Cue.POINTING
    elif (
        len(points)
        and not finished_role
        and speed < params.still_speed
        and clearance >= params.clear
    ):
        cue = Cue.WATCHING if arms_moving else Cue.WAITING
    else:
        cue = Cue.OTHER
    return CueReading(
        cue,
        holds_role,
        finished_role,
        reversals,
        span,
        speed,
        clearance,
        float(offered_force),
        arms_moving,
    )


def _points(name: str, places: ArrayLike | None) -> FloatArray | None:
    """``places`` as finite (K, 2) table-plane points (``None`` stays ``None``)."""
    if places is None:
        return None
    points = np.asarray(places, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2 or not np.all(np.isfinite(points)):
        raise ValueError(f"{name} must be finite (K, 2) table-plane points, got {points.shape}")
    return points


def _distance(points: FloatArray, places: FloatArray | None) -> float:
    """From the last of ``points`` to the nearest of ``places`` (inf: either is empty)."""
    if not len(points) or places is None or not len(places):
        return math.inf
    return float(np.min(np.linalg.norm(places - points[-1], axis=1)))


def _sweep(stamps: FloatArray, points: FloatArray, params: CueParams) -> tuple[int, float]:
    """How often the binned motion turns back along its main axis, and its span there."""
    if len(points) < 3:
        return 0, 0.0
    edges = np.floor((stamps - stamps[0]) / params.bin).astype(np.int64)
    bins = np.array([points[edges == k].mean(axis=0) for k in np.unique(edges)])
    if len(bins) < 3:
        return 0, 0.0
    centred = bins - bins.mean(axis=0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    along = centred @ axes[0]
    span = float(along.max() - along.min())
    steps = np.diff(along)
    strokes = np.sign(steps[np.abs(steps) >= params.min_stroke])
    reversals = int(np.count_nonzero(strokes[1:] != strokes[:-1])) if len(strokes) > 1 else 0
    return reversals, span


def _mean_speed(stamps: FloatArray, points: FloatArray) -> float:
    if len(points) < 2 or stamps[-1] <= stamps[0]:
        return 0.0
    path = float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))
    return path / float(stamps[-1] - stamps[0])


def _default_likelihoods() -> Mapping[PersonRole, Mapping[Cue, float]]:
    # Relative likelihoods: per cue, how much more often one role shows it than another.
    # WORKING, POINTING and WAITING tell the roles apart; WATCHING only against a partner
    # (an instructor and a student both watch the robot); OTHER tells nothing.
    table = {  # WORKING, POINTING, WATCHING, WAITING, OTHER
        PersonRole.INSTRUCTOR: (0.05, 1.0, 1.0, 0.6, 1.0),
        PersonRole.PARTNER: (1.0, 0.07, 0.6, 0.6, 1.0),
        PersonRole.STUDENT: (0.05, 0.07, 1.0, 1.0, 1.0),
    }
    return MappingProxyType(
        {role: MappingProxyType(dict(zip(Cue, row, strict=True))) for role, row in table.items()}
    )


@dataclass(frozen=True, slots=True)
class RoleParams:
    """The filter's model and the switch's hysteresis (``docs/roles.md``).

    Attributes:
        likelihoods: per role, the relative likelihood of each cue: only the ratios between
            the roles for one cue matter (a cue equally likely under every role tells
            nothing), so a row need not sum to 1.
        evidence_time: seconds of cues that count as one independent observation: a cue's
            log-likelihood is weighted by ``dt / evidence_time``.
        role_time: the seconds a person keeps a role on average: the belief drifts towards
            uniform at ``1 / role_time``.
        start_confidence: the probability the belief starts with on the role the robot's
            first mode answers (the rest shared evenly).
        enter: the probability a role must reach for the robot to switch to its answer.
        dwell: seconds it must stay there first.
        min_hold: seconds after a switch before the next may happen.
    """

    likelihoods: Mapping[PersonRole, Mapping[Cue, float]] = field(
        default_factory=_default_likelihoods
    )
    evidence_time: float = 1.0
    role_time: float = 30.0
    start_confidence: float = 0.8
    enter: float = 0.8
    dwell: float = 0.5
    min_hold: float = 3.0

    def __post_init__(self) -> None:
        for name in ("evidence_time", "role_time"):
            value = getattr(self, name)
            if not (is_finite_real(value) and value > 0):
                raise ValueError(f"RoleParams.{name} must be a number > 0, got {value!r}")
        for name in ("dwell", "min_hold"):
            value = getattr(self, name)
            if not (is_finite_real(value) and value >= 0):
                raise ValueError(f"RoleParams.{name} must be a number >= 0, got {value!r}")
        for name in ("start_confidence", "enter"):
            value = getattr(self, name)
            if not (is_finite_real(value) and 1 / 3 < value < 1):
                raise ValueError(f"RoleParams.{name} must be a number in (1/3, 1), got {value!r}")
        table = self.likelihoods
        if not isinstance(table, Mapping) or set(table) != set(PersonRole):
            raise ValueError(
                f"RoleParams.likelihoods must map every role {[r.value for r in PersonRole]} "
                f"to its cues' probabilities, got {table!r}"
            )
        for role, row in table.items():
            if not isinstance(row, Mapping) or set(row) != set(Cue):
                raise ValueError(
                    f"RoleParams.likelihoods[{role.value!r}] must give every cue "
                    f"{[c.value for c in Cue]} a probability, got {row!r}"
                )
            if not all(is_finite_real(v) and 0 < v <= 1 for v in row.values()):
                raise ValueError(
                    f"RoleParams.likelihoods[{role.value!r}] must be numbers in (0, 1], got "
                    f"{dict(row)!r}"
                )


@dataclass(frozen=True, slots=True)
class RoleBelief:
    """The probability of each role of the person at time ``t``."""

    t: float
    probabilities: Mapping[PersonRole, float]

    def __post_init__(self) -> None:
        if not is_finite_real(self.t):
            raise ValueError(f"RoleBelief.t must be a finite number, got {self.t!r}")
        values = self.probabilities
        if set(values) != set(PersonRole) or not all(
            is_finite_real(p) and 0 <= p <= 1 for p in values.values()
        ):
            raise ValueError(f"RoleBelief needs a probability for every role, got {values!r}")
        object.__setattr__(self, "probabilities", MappingProxyType(dict(values)))

    @property
    def likeliest(self) -> PersonRole:
        """The most probable role (ties: in :class:`PersonRole`'s order)."""
        return max(PersonRole, key=lambda role: self.probabilities[role])

    def to_dict(self) -> dict[str, float]:
        return {role.value: round(float(p), 6) for role, p in self.probabilities.items()}


def initial_belief(t: float, mode: Mode, params: RoleParams | None = None) -> RoleBelief:
    """The belief at ``t`` of a robot starting in ``mode``: ``start_confidence`` on the role
    it answers."""
    params = RoleParams() if params is None else params
    answered = role_answered_by(Mode(mode))
    rest = (1 - params.start_confidence) / (len(PersonRole) - 1)
    return RoleBelief(
        t, {role: params.start_confidence if role is answered else rest for role in PersonRole}
    )


def update_belief(
    belief: RoleBelief, t: float, cue: Cue, params: RoleParams | None = None
) -> RoleBelief:
    """The belief at ``t`` after seeing ``cue`` (see the module doc). A ``t`` before the
    belief's counts as the same instant: the cue is weighed with no time. ``ValueError`` on a
    non-finite time or an unknown cue."""
    params = RoleParams() if params is None else params
    if not is_finite_real(t):
        raise ValueError(f"t must be a finite number of seconds, got {t!r}")
    try:
        seen = Cue(cue)
    except ValueError:
        raise ValueError(f"cue must be one of {[c.value for c in Cue]}, got {cue!r}") from None
    dt = max(0.0, float(t) - belief.t)
    roles = tuple(PersonRole)
    prior = np.array([belief.probabilities[role] for role in roles])
    stay = math.exp(-dt / params.role_time)
    prior = stay * prior + (1 - stay) / len(roles)
    weight = dt / params.evidence_time
    relative = np.array([params.likelihoods[role][seen] for role in roles])
    likelihood = (relative / relative.max()) ** weight  # the same ratios, none underflows
    posterior = prior * likelihood
    posterior /= posterior.sum()
    return RoleBelief(max(float(t), belief.t), dict(zip(roles, posterior.tolist(), strict=True)))


class ModeSource(StrEnum):
    """Where the robot's mode came from."""

    START = "start"
    """The mode the robot was started in."""

    INFERRED = "inferred"
    """The filter: the person's role was likely enough for long enough."""

    TABLET = "tablet"
    """Told on the tablet; it stays until the tablet hands it back to inference."""


@dataclass(frozen=True, slots=True)
class ModeDecision:
    """The robot's mode at ``t`` with what it was decided from.

    Attributes:
        t: when.
        mode: the mode to run.
        previous: the mode before this decision.
        source: where the mode came from.
        belief: the filter's belief at ``t``.
        reason: one line for people.
    """

    t: float
    mode: Mode
    previous: Mode
    source: ModeSource
    belief: RoleBelief
    reason: str

    @property
    def switched(self) -> bool:
        """Whether this decision changes the mode."""
        return self.mode is not self.previous


class ModeSwitcher:
    """The robot's mode over an episode: the filter's belief turned into a mode with
    hysteresis, or the tablet's mode while it pins one. Feed it a cue every cue period
    (:meth:`observe`); tell it the tablet's choice with :meth:`tell`."""

    def __init__(self, t: float, mode: Mode, params: RoleParams | None = None) -> None:
        self.params = RoleParams() if params is None else params
        self.mode = Mode(mode)
        self.belief = initial_belief(t, self.mode, self.params)
        self.pinned = False
        """Whether the tablet's mode holds (inference paused)."""
        self._switched_at = float(t)
        self._above_since: dict[PersonRole, float] = {}

    def observe(self, t: float, cue: Cue) -> ModeDecision:
        """Weigh ``cue`` seen at ``t`` and return the mode to run from now."""
        params = self.params
        self.belief = belief = update_belief(self.belief, t, cue, params)
        previous = self.mode
        now = belief.t
        for role, p in belief.probabilities.items():
            if p >= params.enter:
                self._above_since.setdefault(role, now)
            else:
                self._above_since.pop(role, None)
        if self.pinned:
            return ModeDecision(now, previous, previous, ModeSource.TABLET, belief, "pinned")
        role = belief.likeliest
        answer = ANSWER[role]
        since = self._above_since.get(role)
        ready = (
            answer is not previous
            and since is not None
            and now - since >= params.dwell
            and now - self._switched_at >= params.min_hold
        )
        if not ready or since is None:
            why = f"the person likeliest {role.value} at {belief.probabilities[role]:.2f}"
            return ModeDecision(now, previous, previous, ModeSource.INFERRED, belief, why)
        self.mode, self._switched_at = answer, now
        p = belief.probabilities[role]
        reason = (
            f"the person is likely {_article(role)} {role.value} (P {p:.2f} >= "
            f"{params.enter:.2f} for {now - since:.2f} s): {answer.value} mode"
        )
        return ModeDecision(now, answer, previous, ModeSource.INFERRED, belief, reason)

    def tell(self, t: float, mode: Mode | str | None) -> ModeDecision:
        """The tablet's choice at ``t``: a mode pins it (the belief is set to that mode's
        person role, so inference resumes from there when released); ``None`` hands the mode
        back to inference. ``ValueError`` (nothing changed) on an unknown mode."""
        if not is_finite_real(t):
            raise ValueError(f"t must be a finite number of seconds, got {t!r}")
        previous = self.mode
        if mode is None:
            self.pinned = False
            self._above_since.clear()  # the dwell starts again: the pin was a choice
            return ModeDecision(
                max(float(t), self.belief.t),
                previous,
                previous,
                ModeSource.INFERRED,
                self.belief,
                "the tablet hands the mode back to inference",
            )
        try:
            chosen = Mode(mode)
        except ValueError:
            raise ValueError(
                f"mode must be one of {[m.value for m in Mode]} or None, got {mode!r}"
            ) from None
        now = max(float(t), self.belief.t)
        self.pinned, self.mode, self._switched_at = True, chosen, now
        self.belief = initial_belief(now, chosen, self.params)
        self._above_since.clear()
        return ModeDecision(
            now, chosen, previous, ModeSource.TABLET, self.belief, f"told {chosen.value} mode"
        )


def _article(role: PersonRole) -> str:
    return "an" if role.value[0] in "aeiou" else "a"


__all__ = [
    "ANSWER",
    "Cue",
    "CueParams",
    "CueReading",
    "ModeDecision",
    "ModeSource",
    "ModeSwitcher",
    "PersonRole",
    "RoleBelief",
    "RoleParams",
    "initial_belief",
    "read_cue",
    "role_answered_by",
    "update_belief",
]
