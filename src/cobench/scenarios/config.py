"""What one scenario episode is asked to do, and what it reports (the contract of
:func:`cobench.scenarios.run_scenario`).

A scenario is one of the paper's figures played on the simulated workbench with a simulated
person: ``fig4`` (the robot as a student), ``fig5`` (peers), ``fig6`` (the robot as
an instructor). An episode is a scenario with a seed, a :class:`Policy` (the paper's planner
or a baseline) and a :class:`Variation` (how this human and this table differ from the
nominal ones), so experiments can run the same randomized episodes under each policy.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from enum import StrEnum
from types import MappingProxyType
from typing import Any, cast

import numpy as np

from cobench.planning import Mode
from cobench.planning.params import PlannerParams, TriggerReading
from cobench.scenarios.registry import MODE_SCENARIOS, SCENARIOS, scenario
from cobench.scene.layout import BLOCK_NAMES
from cobench.socialforce import AxisScaling, SocialForceParams

__all__ = [
    "CONFLICT_DISTANCE",
    "EXTENSIONS",
    "INSTRUCTOR_ONLY",
    "MODE_SCENARIOS",
    "SCENARIOS",
    "EpisodeMetrics",
    "ForceReading",
    "Policy",
    "ScenarioConfig",
    "ScenarioResult",
    "Variation",
    "extensions_of",
    "policies_of",
]
from cobench.validation import finite_above

BLOCK_SHIFT_LIMIT = 0.025
"""Largest block displacement (m, per axis) a sampled variation applies: the shipped skills
are tested to build the structure with blocks moved this far."""


class Policy(StrEnum):
    """Who decides what the robot does: the paper's planner or a baseline that isolates one
    part of it (``docs/evaluation.md`` says what each one tells).

    Every policy plays the same episodes (seeds, people, tables) and, within a mode, is held to
    the same completion criterion.
    """

    SOCIAL = "social"
    """The paper's planner in the scenario's mode, on the person's social force."""

    PROXIMITY = "proximity"
    """The paper's planner on a force made of the hand's current distance alone (no window, no
    covariance, no inertia): whether the ellipse matters."""

    FIXED_ORDER = "fixed-order"
    """Steps in a fixed valid order (the task's own), ignoring the person except through the
    safety monitor; the instructor counts a lesson taken up once it has shown all of it."""

    ORACLE = "oracle"
    """The paper's planner told the person's true intent (their role, their next step, whether
    they have learned the lesson) instead of reading it: the upper bound."""

    RANDOM = "random"
    """No social force: roles in a random order, run straight through (student and peer
    mode); the instructor's trigger read from noise."""

    FULL_DEMO = "full-demo"
    """Instructor mode only: the paper's planner showing the whole skill every round."""

    NO_DEMO = "no-demo"
    """Instructor mode only: the paper's planner never demonstrating (the student must learn
    without being shown)."""

    INTENT = "intent"
    """Beyond the paper, peer and student mode: the paper's planner told the probability that
    the person heads for each role (peer) or means each ready next step (student), from a
    Bayesian filter over their hand's motion and social force (``cobench.planning.intent``),
    instead of reading the force itself."""

    ROLES = "roles"
    """Beyond the paper, every mode: the paper's planner whose mode is not fixed: the robot
    infers the role the person takes (instructor, partner or student) from what it sees them
    do and switches to the mode that answers it, with hysteresis
    (``cobench.planning.roles``)."""


INSTRUCTOR_ONLY: frozenset[Policy] = frozenset({Policy.FULL_DEMO, Policy.NO_DEMO})
"""Policies that only the instructor mode has (they change how lessons are shown)."""


EXTENSIONS: Mapping[Policy, frozenset[Mode]] = MappingProxyType(
    {
        Policy.INTENT: frozenset({Mode.PEER, Mode.STUDENT}),
        Policy.ROLES: frozenset(Mode),
    }
)
"""The policies that go beyond the paper, with the modes they exist in: measured against the
paper's planner in studies of their own, not among the baselines."""


def policies_of(mode: Mode) -> tuple[Policy, ...]:
    """The policies an experiment in ``mode`` compares (the baselines), the paper's planner
    first."""
    return tuple(
        p
        for p in Policy
        if p not in EXTENSIONS and (mode is Mode.INSTRUCTOR or p not in INSTRUCTOR_ONLY)
    )


def extensions_of(mode: Mode) -> tuple[Policy, ...]:
    """The policies beyond the paper that ``mode`` has."""
    return tuple(p for p, modes in EXTENSIONS.items() if mode in modes)


ARM_READINGS: tuple[str, ...] = ("trail", "projection")
"""How a study's simulated people read a moving arm: by where it closes in (``trail``, the
default), or by its social force, the ellipse its gripper's motion projects (``projection``:
``Variation.projects_arm``)."""


@dataclass(frozen=True, slots=True)
class Variation:
    """How one episode's human and table differ from the nominal ones.

    Attributes:
        speed: the human's speed factor: every scripted motion takes ``duration / speed``.
        reaction: seconds the human takes to react to what the robot does.
        gesture_noise: standard deviation (m) of the human's aim and of the hand's jitter.
        block_shifts: ``(block, dx, dy)`` displacements (m) applied to the blocks before the
            episode starts.
        hesitation: probability that one of the human's reaches starts after a pause.
        projects_arm: the human reads a moving arm by its social force (its gripper's
            ellipse, projected from its seen motion as the robot projects the hand's) instead
            of by where it closes in: a fig5 partner then yields a block once the arm's
            ellipse covers it (``docs/people.md``). Off by default.
    """

    speed: float = 1.0
    reaction: float = 0.4
    gesture_noise: float = 0.004
    block_shifts: tuple[tuple[str, float, float], ...] = ()
    hesitation: float = 0.0
    projects_arm: bool = False

    def __post_init__(self) -> None:
        for name in ("speed", "reaction"):
            object.__setattr__(self, name, finite_above("Variation", name, getattr(self, name), 0))
        noise = self.gesture_noise
        if isinstance(noise, bool) or not isinstance(noise, int | float) or not 0 <= noise < 1:
            raise ValueError(
                f"Variation.gesture_noise must be a finite number of metres >= 0, got {noise!r}"
            )
        object.__setattr__(self, "gesture_noise", float(noise))
        hesitation = self.hesitation
        if (
            isinstance(hesitation, bool)
            or not isinstance(hesitation, int | float)
            or not 0 <= hesitation <= 1
        ):
            raise ValueError(
                f"Variation.hesitation must be a probability in [0, 1], got {hesitation!r}"
            )
        object.__setattr__(self, "hesitation", float(hesitation))
        if not isinstance(self.projects_arm, bool):
            raise ValueError(
                f"Variation.projects_arm must be True or False, got {self.projects_arm!r}"
            )
        shifts = []
        for entry in self.block_shifts:
            if not isinstance(entry, tuple | list) or len(entry) != 3:
                raise ValueError(f"Variation.block_shifts: expected (block, dx, dy), got {entry!r}")
            block, dx, dy = entry
            if block not in BLOCK_NAMES:
                raise ValueError(
                    f"Variation.block_shifts: unknown block {block!r}; the blocks are "
                    f"{list(BLOCK_NAMES)}"
                )
            if not all(math.isfinite(v) and abs(v) <= BLOCK_SHIFT_LIMIT for v in (dx, dy)):
                raise ValueError(
                    f"Variation.block_shifts: {block!r} moved by ({dx}, {dy}) m; each axis must "
                    f"be within ±{BLOCK_SHIFT_LIMIT} m"
                )
            shifts.append((str(block), float(dx), float(dy)))
        object.__setattr__(self, "block_shifts", tuple(shifts))

    @classmethod
    def sample(cls, rng: np.random.Generator) -> Variation:
        """A random human and table: speed in [0.8, 1.25], reaction in [0.2, 0.8] s, gesture
        noise in [2, 8] mm, each block moved by up to ``BLOCK_SHIFT_LIMIT`` per axis, a
        hesitation probability in [0, 0.3]."""
        speed = float(rng.uniform(0.8, 1.25))
        reaction = float(rng.uniform(0.2, 0.8))
        noise = float(rng.uniform(0.002, 0.008))
        shifts = tuple(
            (name, *(float(v) for v in rng.uniform(-BLOCK_SHIFT_LIMIT, BLOCK_SHIFT_LIMIT, 2)))
            for name in BLOCK_NAMES
        )
        hesitation = float(rng.uniform(0.0, 0.3))
        return cls(speed, reaction, noise, shifts, hesitation)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (``projects_arm`` only when set)."""
        found: dict[str, Any] = {
            "speed": self.speed,
            "reaction": self.reaction,
            "gesture_noise": self.gesture_noise,
            "block_shifts": [list(entry) for entry in self.block_shifts],
            "hesitation": self.hesitation,
        }
        if self.projects_arm:
            found["projects_arm"] = True
        return found


HAND_EXTENT = 0.10
"""A hand's reach around the point the tracker reports (m): the glove's 4 cm half-width, the
fingers beyond it and the tracker's error. The smallest semi-axis a scenario robot gives a
hand's ellipse, so a still hand touching a block (its centre 8 cm from the block's) still
exerts its force on the block."""

HAND_SOURCES = ("model", "tracker")
"""Where an episode's hand samples come from (``cobench.scenarios.hand_sensing``)."""

WORKSPACES = ("keyframes", "path", "path+objects")
TRIGGER_READINGS = ("max", "goal")


@dataclass(frozen=True, slots=True)
class ForceReading:
    """How the scenario robot reads the person's social force and acts on it: the choices the
    paper leaves open, each one an axis an evaluation can ablate (``docs/people.md`` and
    ``docs/evaluation.md`` give the reasons for the defaults).

    Attributes:
        ellipse_floor: the ellipse's smallest semi-axis (m); the estimator's own default is
            0.01, a point; ``HAND_EXTENT`` stands for a hand and the tracker's error. Also the
            radius of the proximity baseline's force.
        workspace: where the force on a skill is read: ``keyframes`` (the gripper's),
            ``path`` (and the line between them) or ``path+objects`` (and the objects the
            skill works on).
        trigger: instructor: ``max`` over the lesson's workspace, or at its ``goal`` keyframe.
        window: seconds of hand motion the ellipse is fitted to (the paper's 0.75).
        axes: ``sigma`` (semi-axes ``2·sqrt(λ)``) or ``eigenvalue`` (``λ``, the paper's words).
        lead: the ellipse's centre, ``mean + lead·(latest − mean)`` (1: the paper).
        min_force, abort_threshold, halt_threshold, trigger_threshold: the planner's
            thresholds (:class:`~cobench.planning.PlannerParams`).
    """

    ellipse_floor: float = HAND_EXTENT
    workspace: str = "path+objects"
    trigger: str = "max"
    window: float = 0.75
    axes: str = "sigma"
    lead: float = 1.0
    min_force: float = 0.2
    abort_threshold: float = 0.3
    halt_threshold: float = -0.5
    trigger_threshold: float = 0.5

    @property
    def trigger_reading(self) -> TriggerReading:
        """``trigger`` as the planner's parameter."""
        return "goal" if self.trigger == "goal" else "max"

    @property
    def planner(self) -> PlannerParams:
        """The planner's parameters this reading gives."""
        return PlannerParams(
            min_force=self.min_force,
            abort_threshold=self.abort_threshold,
            halt_threshold=self.halt_threshold,
            trigger_threshold=self.trigger_threshold,
            trigger_reading=self.trigger_reading,
        )

    @property
    def estimator(self) -> SocialForceParams:
        """The social force estimator's parameters this reading gives."""
        # SocialForceParams refuses an unknown axes value itself
        return SocialForceParams(
            window=self.window,
            axes=cast(AxisScaling, self.axes),
            lead=self.lead,
            min_axis=self.ellipse_floor,
        )

    def __post_init__(self) -> None:
        floor = self.ellipse_floor
        if isinstance(floor, bool) or not isinstance(floor, int | float) or not 0 <= floor < 0.5:
            raise ValueError(
                f"ForceReading.ellipse_floor must be a number of metres in [0, 0.5), got {floor!r}"
            )
        object.__setattr__(self, "ellipse_floor", float(floor))
        if self.workspace not in WORKSPACES:
            raise ValueError(
                f"ForceReading.workspace must be one of {WORKSPACES}, got {self.workspace!r}"
            )
        if self.trigger not in TRIGGER_READINGS:
            raise ValueError(
                f"ForceReading.trigger must be one of {TRIGGER_READINGS}, got {self.trigger!r}"
            )
        for name in (
            "window",
            "lead",
            "min_force",
            "abort_threshold",
            "halt_threshold",
            "trigger_threshold",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"ForceReading.{name} must be a number, got {value!r}")
            object.__setattr__(self, name, float(value))
        try:  # the estimator and the planner check their own ranges, with their own words
            self.estimator  # noqa: B018
            self.planner  # noqa: B018
        except ValueError as error:
            raise ValueError(f"ForceReading: {error}") from None

    def changes(self) -> dict[str, Any]:
        """The fields that differ from the defaults (an ablation's name for this reading)."""
        default = ForceReading()
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if getattr(self, f.name) != getattr(default, f.name)
        }


@dataclass(frozen=True, slots=True)
class ScenarioConfig:
    """One episode to run.

    Attributes:
        scenario: ``fig4``, ``fig5`` or ``fig6``.
        seed: seeds the simulator, the human and the planner's tie-breaking.
        policy: the paper's planner or a baseline.
        variation: the human and table of this episode.
        order: instructor: the skill node ids to teach, in order (``None``: the scenario's
            default, the paper's order).
        max_time: simulated seconds after which the episode stops, completed or not.
        hand_dropout: ``(start, duration)`` in sim seconds during which no hand sample
            reaches the robot (a tracker dropout), or ``None``.
        reading: how the robot reads the person's social force.
        hand: where the robot's hand samples come from: ``"model"`` (the true hand with the
            error, latency and misses fitted from the tracker; fast) or ``"tracker"`` (the
            hand tracker on the virtual Kinect's rendered point clouds at 15 Hz).
    """

    scenario: str
    seed: int = 0
    policy: Policy = Policy.SOCIAL
    variation: Variation = field(default_factory=Variation)
    order: tuple[str, ...] | None = None
    max_time: float = 120.0
    hand_dropout: tuple[float, float] | None = None
    reading: ForceReading = field(default_factory=ForceReading)
    hand: str = "model"

    def __post_init__(self) -> None:
        scenario(self.scenario)
        if self.hand not in HAND_SOURCES:
            raise ValueError(
                f"hand must be one of {HAND_SOURCES}, got {self.hand!r}"
            )  # ValueError naming the suite if unknown
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed must be an int >= 0, got {seed!r}")
        try:
            object.__setattr__(self, "policy", Policy(self.policy))
        except ValueError:
            raise ValueError(
                f"policy must be one of {[p.value for p in Policy]}, got {self.policy!r}"
            ) from None
        if self.policy in INSTRUCTOR_ONLY and self.mode is not Mode.INSTRUCTOR:
            raise ValueError(
                f"policy {self.policy.value!r} changes how lessons are shown: it needs an "
                f"instructor scenario, and {self.scenario} is {self.mode.value} mode (expected "
                f"one of {[p.value for p in policies_of(self.mode)]})"
            )
        modes = EXTENSIONS.get(self.policy)
        if modes is not None and self.mode not in modes:
            raise ValueError(
                f"policy {self.policy.value!r} exists in {sorted(m.value for m in modes)} mode, "
                f"and {self.scenario} is {self.mode.value} mode (expected one of "
                f"{[p.value for p in (*policies_of(self.mode), *extensions_of(self.mode))]})"
            )
        limit = self.max_time
        if isinstance(limit, bool) or not isinstance(limit, int | float) or not 0 < limit < 1e6:
            raise ValueError(f"max_time must be a number of seconds in (0, 1e6), got {limit!r}")
        if self.order is not None:
            order = tuple(self.order)
            if not order or not all(isinstance(node, str) for node in order):
                raise ValueError(f"order must be a non-empty list of skill node ids, got {order!r}")
            object.__setattr__(self, "order", order)
        if self.hand_dropout is not None:
            window = self.hand_dropout
            ok = isinstance(window, tuple | list) and len(window) == 2
            if ok:
                start, duration = window
                ok = all(
                    isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                    for v in window
                ) and (start >= 0 and duration > 0)
            if not ok:
                raise ValueError(
                    f"hand_dropout must be (start >= 0, duration > 0) in s, got {window!r}"
                )

    @property
    def mode(self) -> Mode:
        """The robot's mode in this scenario."""
        return scenario(self.scenario).mode


@dataclass(frozen=True, slots=True)
class EpisodeMetrics:
    """What an experiment compares between policies (one episode).

    Attributes:
        completed: the scenario's goal was reached (fig4, fig5: the structure is built and
            the task tree is done; fig6: every lesson was taken up, except under the random
            baseline, which does not teach: there the structure built and the tree done).
        completion_time: sim seconds to completion, or ``None`` if not completed.
        conflicts: how many times the hand came within ``CONFLICT_DISTANCE`` of a moving
            robot arm (each entry counts once).
        aborts: how many times the robot aborted a role.
        protective_stops: how many times the speed-and-separation monitor stopped an arm.
        idle_time: sim seconds before completion in which no arm was doing task work or a
            demonstration (a retreat to rest is idle; a paused or halted skill is not).
        min_separation: smallest distance (m) from the hand to a moving part of a robot arm
            (``inf`` if no arm ever moved).
        skills_run: how many skill executions started (demonstrations included).
        guided: student mode (fig4): the fraction of the robot's skill executions that ran
            the skill the instructor last gestured at; ``None`` in the other scenarios.
        human_idle, robot_idle, concurrent: Hoffman's fluency metrics, % of the task time
            (to completion, or to the end) the person was idle, the robot was idle, and both
            were active (``docs/evaluation.md``).
        functional_delay: mean seconds from one agent finishing an activity to the other,
            idle, starting one (``None``: no hand-over); ``functional_delay_share`` their sum
            as % of the task time.
        followed_intent: student mode: the fraction of the robot's skill starts that were
            the step the instructor meant next (their own order, whether or not they had
            gestured yet).
        wasted_reaches: peer mode: how many of the person's reaches went for a role the
            robot held while they reached (so they had to turn away or wait).
        take_up_rounds, take_up_time: instructor mode: per lesson done, the mean number of
            demonstration rounds and seconds from the lesson's start to its completion.
    """

    completed: bool
    completion_time: float | None
    conflicts: int
    aborts: int
    protective_stops: int
    idle_time: float
    min_separation: float
    skills_run: int
    guided: float | None = None
    human_idle: float | None = None
    robot_idle: float | None = None
    concurrent: float | None = None
    functional_delay: float | None = None
    functional_delay_share: float | None = None
    followed_intent: float | None = None
    wasted_reaches: int | None = None
    take_up_rounds: float | None = None
    take_up_time: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (an infinite separation becomes ``None``)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        if math.isinf(self.min_separation):
            out["min_separation"] = None
        return out


CONFLICT_DISTANCE = 0.10
"""The hand within this distance (m) of a moving arm counts as a conflict."""


@dataclass(frozen=True, slots=True)
class ScenarioResult:
    """One episode's outcome: the JSON of ``cobench run`` plus the metrics.

    Attributes:
        config: what was run.
        completed, sim_time, min_separation: as in :class:`EpisodeMetrics` (``sim_time`` is
            when the episode stopped).
        events: every event, oldest first, each ``{"t", "agent", "type", "node", ...}``.
        metrics: the numbers an experiment compares.
        learned_order: student mode: the skill node ids in the order the robot was led
            through them (the task's learned preferred ordering); empty otherwise.
        stop_reason: why the episode stopped early (a simulated person's malformed
            command), or ``None``.
        timeline: who was active when (``cobench.scenarios.fluency.Activity`` intervals).
        person: what the simulated person was drawn as (their intent, compliance, learning
            rate...), for analyses by kind of person; empty for a person from outside.
        intent: under the intent policy, the calibration of the robot's beliefs against
            the person's true role (``cobench.scenarios.intent.score_beliefs``); else empty.
        roles: under the roles policy, the robot's mode switches and the cues it saw, and
            in the roles scenario how it followed the person's changes of role; else empty.
    """

    config: ScenarioConfig
    completed: bool
    sim_time: float
    min_separation: float
    events: Sequence[Mapping[str, Any]]
    metrics: EpisodeMetrics
    learned_order: tuple[str, ...] = ()
    stop_reason: str | None = None
    timeline: Sequence[Any] = ()
    person: Mapping[str, Any] = field(default_factory=dict)
    intent: Mapping[str, Any] = field(default_factory=dict)
    roles: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The object ``cobench run ... --json`` prints (``intent`` and ``roles`` only when
        there is one)."""
        return {
            "scenario": self.config.scenario,
            "mode": self.config.mode.value,
            "seed": self.config.seed,
            "policy": self.config.policy.value,
            "hand": self.config.hand,
            "completed": self.completed,
            "sim_time": self.sim_time,
            "min_separation": (None if math.isinf(self.min_separation) else self.min_separation),
            "events": [dict(event) for event in self.events],
            "metrics": self.metrics.to_dict(),
            "variation": self.config.variation.to_dict(),
            "learned_order": list(self.learned_order),
            "stop_reason": self.stop_reason,
            "timeline": [
                {
                    "agent": str(a.agent),
                    "lane": a.lane,
                    "start": round(a.start, 4),
                    "end": round(a.end, 4),
                    "label": a.label,
                }
                for a in self.timeline
            ],
            "person": dict(self.person),
            **({"intent": dict(self.intent)} if self.intent else {}),
            **({"roles": dict(self.roles)} if self.roles else {}),
        }
