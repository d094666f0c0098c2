"""Kinesthetic training (paper §III-C, docs/design.md §4): pose the arm, set keyframes, save.

``KinestheticTrainer`` reads keyframes from any ``ArmController`` (a real arm moved by hand
with its motors off, the simulated one jogged in the UI, or a fake in tests)::

    trainer = KinestheticTrainer(arm, world)
    trainer.start("pickup_red", features, reference="red_block")
    ...pose the arm...; trainer.set_keyframe()
    ...pose again...;   trainer.set_keyframe()
    skill = trainer.finish()

A keyframe records the skill's joint and finger features from the arm (clipped into their
limits, which a measured angle can overshoot slightly), and, when it has a
reference object (the ``reference`` given to ``set_keyframe``, else the one given to
``start``), the TCP's offset from that object (``tcp_from_{object}_x/y/z``). The reference is
stored per keyframe in ``SkillState.extras["reference"]`` (``None``: joints only).

Training a skill that already exists (``start(..., existing=skill)``) densifies its graph:
each new keyframe that is *near* a state of the existing skill reuses that state, new ones are
added, and every edge of the demonstration is reinforced by one. Near means: the same features
recorded (hence the same reference), and every value within its tolerance (``Nearness``: by
default 0.05 rad for joints, 2 mm for fingers, 1 cm for object offsets). A demonstration
reuses each existing state at most once, so a demonstration that returns to its start makes
a new state rather than a loop. ``record_execution`` reinforces the edges an execution
followed.
"""

from __future__ import annotations

import enum
import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import numpy as np
import numpy.typing as npt

from cobench.robot.controller import ArmController
from cobench.robot.youbot import YOUBOT_ARM, ArmSpec
from cobench.skills.features import (
    Feature,
    FeatureKind,
    World,
    feature_arm,
    parse_feature,
    parse_features,
    read_keyframe,
    relative_features,
)
from cobench.skills.model import Skill, SkillError, SkillState, reinforce, state_id, with_states

__all__ = [
    "DEFAULT_REFERENCE",
    "KinestheticTrainer",
    "Nearness",
    "TrainerError",
    "near",
    "record_execution",
]


class TrainerError(RuntimeError):
    """A trainer call out of order (a keyframe before ``start``, ``finish`` with none, ...)."""


class _Default(enum.Enum):
    DEFAULT = "default"


DEFAULT_REFERENCE = _Default.DEFAULT
"""``set_keyframe(reference=DEFAULT_REFERENCE)``: use the reference given to ``start``."""


@dataclass(frozen=True)
class Nearness:
    """How close a new keyframe must be to an existing state to reuse it, per feature kind.

    ``per_feature`` overrides the tolerance of single features by name (the lab format's
    ``NearbyThresholds``).
    """

    joint: float = 0.05
    """rad (about 3°)."""
    finger: float = 0.002
    """m."""
    relative: float = 0.01
    """m, per axis of an object-relative offset."""
    per_feature: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "per_feature", MappingProxyType(dict(self.per_feature)))
        for what, value in (
            ("joint", self.joint),
            ("finger", self.finger),
            ("relative", self.relative),
            *self.per_feature.items(),
        ):
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"Nearness: tolerance {what!r} must be >= 0, got {value!r}")

    def tolerance(self, feature: Feature) -> float:
        """The tolerance of ``feature``."""
        if feature.name in self.per_feature:
            return float(self.per_feature[feature.name])
        if feature.kind is FeatureKind.JOINT:
            return self.joint
        if feature.kind is FeatureKind.FINGER:
            return self.finger
        return self.relative


def near(
    a: Mapping[str, float],
    b: Mapping[str, float],
    nearness: Nearness = Nearness(),
    arm: ArmSpec = YOUBOT_ARM,
) -> float | None:
    """How near two keyframes' values are: the largest difference over its tolerance (<= 1), or
    ``None`` if they record different features or a value differs by more than its tolerance."""
    if set(a) != set(b):
        return None
    worst = 0.0
    for name in a:
        tol = nearness.tolerance(parse_feature(name, arm))
        diff = abs(a[name] - b[name])
        if diff > tol:
            return None
        worst = max(worst, diff / tol if tol > 0 else 0.0)
    return worst


def record_execution(skill: Skill, visited: Sequence[str], amount: float = 1.0) -> Skill:
    """The skill with each edge between consecutive ``visited`` states reinforced by ``amount``
    (an execution that followed them); ``SkillError`` naming an unknown state.

    These are the counts the played path follows, so this can change the path; to record a
    confirmed execution without changing it, count its visits
    (:func:`cobench.skills.visits.count_execution`, ``SkillLibrary.reinforce``)."""
    route = list(visited)
    for sid in route:
        if sid not in skill.states:
            raise SkillError(f"skill {skill.name!r}: the execution visited unknown state {sid!r}")
    if not (math.isfinite(amount) and amount > 0):
        raise ValueError(f"amount must be a positive number, got {amount!r}")
    return reinforce(skill, route, amount)


@dataclass(frozen=True)
class _Session:
    name: str
    features: tuple[str, ...]
    reference: str | None
    existing: Skill | None
    keyframes: tuple[SkillState, ...] = ()


class KinestheticTrainer:
    """Records keyframes from ``controller`` into a skill.

    Args:
        controller: the arm being posed.
        world: where objects are, for object-relative keyframes (optional).
        end_effector: where the TCP is (world, m); ``controller.end_effector_position`` by
            default.
        nearness: tolerances for reusing an existing skill's states.
        arm: the arm's description (joint count).
    """

    def __init__(
        self,
        controller: ArmController,
        world: World | None = None,
        *,
        end_effector: Callable[[], npt.ArrayLike] | None = None,
        nearness: Nearness = Nearness(),
        arm: ArmSpec = YOUBOT_ARM,
    ) -> None:
        self.controller = controller
        self.world = world
        self.end_effector = end_effector or controller.end_effector_position
        self.nearness = nearness
        self.arm = arm
        self._session: _Session | None = None

    # -- state --------------------------------------------------------------------------

    @property
    def training(self) -> bool:
        """Whether a skill is being trained (between ``start`` and ``finish``/``cancel``)."""
        return self._session is not None

    @property
    def keyframes(self) -> tuple[SkillState, ...]:
        """The keyframes set so far, in order (ids provisional until ``finish``)."""
        return () if self._session is None else self._session.keyframes

    def _active(self, action: str) -> _Session:
        if self._session is None:
            raise TrainerError(f"cannot {action}: no skill is being trained; call start() first")
        return self._session

    # -- training -----------------------------------------------------------------------

    def start(
        self,
        name: str,
        features: Sequence[str] | None = None,
        reference: str | None = None,
        existing: Skill | None = None,
    ) -> None:
        """Begin training ``name`` over ``features`` (with ``reference`` as the default object
        of its keyframes). With ``existing``, the demonstration is merged into that skill:
        ``features`` may be left out (they are the existing skill's, and must match if given)
        and ``reference`` defaults to the existing skill's."""
        if self._session is not None:
            raise TrainerError(
                f"already training {self._session.name!r}; finish() or cancel() it first"
            )
        if not isinstance(name, str) or not name:
            raise SkillError(f"a skill needs a non-empty name, got {name!r}")
        if existing is not None:
            if existing.name != name:
                raise SkillError(
                    f"cannot merge a demonstration of {name!r} into skill {existing.name!r}"
                )
            if features is not None and set(features) != set(existing.features):
                raise SkillError(
                    f"skill {name!r} tracks {list(existing.features)}; a demonstration cannot "
                    f"change them to {list(features)}"
                )
            chosen = existing.features
            reference = existing.reference if reference is None else reference
        elif features is None:
            raise SkillError(f"skill {name!r}: give the features to track")
        else:
            chosen = tuple(features)
        if not chosen:
            raise SkillError(f"skill {name!r}: needs at least one feature")
        if len(set(chosen)) != len(chosen):
            raise SkillError(f"skill {name!r}: features repeat: {list(chosen)}")
        parse_features(chosen, self.arm)
        feature_arm(chosen, self.arm)
        self._check_reference(name, chosen, reference)
        self._session = _Session(name, chosen, reference, existing)

    def _check_reference(self, name: str, features: Sequence[str], reference: str | None) -> None:
        if reference is None:
            return
        if not isinstance(reference, str) or not reference:
            raise SkillError(f"skill {name!r}: reference must be an object's name or None")
        missing = [f for f in relative_features(reference) if f not in features]
        if missing:
            raise SkillError(
                f"skill {name!r}: reference {reference!r} needs the features {missing}, which "
                f"the skill does not track (features: {list(features)})"
            )
        if self.world is None:
            raise SkillError(
                f"skill {name!r}: reference {reference!r} needs a World; give the trainer one"
            )

    def set_keyframe(self, reference: str | _Default | None = DEFAULT_REFERENCE) -> SkillState:
        """Record the arm's current state as the next keyframe and return it.

        ``reference``: the object this keyframe is relative to; ``DEFAULT_REFERENCE`` (the
        default) takes the one given to ``start``; ``None`` records joints and fingers only.
        """
        session = self._active("set a keyframe")
        ref = session.reference if reference is DEFAULT_REFERENCE else reference
        assert not isinstance(ref, _Default)
        self._check_reference(session.name, session.features, ref)
        tcp = self._tcp()
        values = self._clipped(
            read_keyframe(session.features, self.controller, ref, self.world, lambda: tcp)
        )
        if not values:
            raise SkillError(
                f"skill {session.name!r}: this keyframe records nothing: it has no joint or "
                "finger features and no reference object"
            )
        taken = set(session.existing.states if session.existing else ()) | {
            k.id for k in session.keyframes
        }
        sid = next(
            s
            for s in (state_id(session.name, values, salt) for salt in itertools.count())
            if s not in taken
        )
        state = SkillState(sid, values, tcp, {"reference": ref})
        self._session = replace(session, keyframes=(*session.keyframes, state))
        return state

    def _clipped(self, values: dict[str, float]) -> dict[str, float]:
        """Joint and finger values clipped into their limits: a measured angle can overshoot a
        mechanical stop a little (a simulated joint limit is soft), and a keyframe beyond a
        limit could not be commanded."""
        out = dict(values)
        for name, value in values.items():
            feature = parse_feature(name, self.arm)
            if feature.kind is FeatureKind.JOINT:
                assert feature.joint is not None
                joint = self.arm.joints[feature.joint]
                out[name] = min(max(value, joint.lower), joint.upper)
            elif feature.kind is FeatureKind.FINGER:
                out[name] = min(max(value, 0.0), self.arm.finger_max)
        return out

    def _tcp(self) -> tuple[float, float, float]:
        v = np.asarray(self.end_effector(), dtype=np.float64)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ValueError(f"the end effector position must be a finite (x, y, z), got {v!r}")
        return float(v[0]), float(v[1]), float(v[2])

    def undo(self) -> SkillState:
        """Remove the last keyframe and return it."""
        session = self._active("undo a keyframe")
        if not session.keyframes:
            raise TrainerError(f"skill {session.name!r}: no keyframe to undo")
        self._session = replace(session, keyframes=session.keyframes[:-1])
        return session.keyframes[-1]

    def cancel(self) -> None:
        """Discard the current demonstration (nothing happens if none is under way)."""
        self._session = None

    def finish(self, goal: bool = True) -> Skill:
        """End the demonstration and return the skill: the first keyframe is an initiate state,
        the last a goal state (if ``goal``), and consecutive keyframes are joined by edges
        (count 1, or reinforced by 1 where the existing skill had them)."""
        session = self._active("finish")
        if not session.keyframes:
            raise TrainerError(
                f"skill {session.name!r}: no keyframes to finish with; set_keyframe() first "
                "or cancel()"
            )
        base = session.existing or Skill(
            session.name, session.features, {}, reference=session.reference
        )
        route: list[str] = []
        added: list[SkillState] = []
        used: set[str] = set()
        for keyframe in session.keyframes:
            match = self._nearest(base, keyframe, used)
            if match is None:
                added.append(keyframe)
                route.append(keyframe.id)
            else:
                used.add(match)
                route.append(match)
        skill = reinforce(with_states(base, added), route)
        initiate = skill.initiate_states + (
            () if route[0] in skill.initiate_states else (route[0],)
        )
        goals = skill.goal_states
        if goal and route[-1] not in goals:
            goals = (*goals, route[-1])
        self._session = None
        return replace(skill, initiate_states=initiate, goal_states=goals)

    def _nearest(self, skill: Skill, keyframe: SkillState, used: set[str]) -> str | None:
        best: tuple[float, str] | None = None
        for sid, state in skill.states.items():
            if sid in used:
                continue
            score = near(state.values, keyframe.values, self.nearness, self.arm)
            if score is not None and (best is None or score < best[0]):
                best = (score, sid)
        return None if best is None else best[1]
