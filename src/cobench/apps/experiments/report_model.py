"""The study a report shows, read and checked: the JSON-able dict an experiment produces (its
command, its episodes and, per mode, the policies' summaries, the paired effects against the
reference policy, the per-episode values, one episode's timeline and the participants at the
browser) as frozen dataclasses (:func:`parse_study`).

A missing key or a wrong type is a ``ValueError`` naming the path into the dict
(``modes[1].summary.social``), raised before anything is drawn or written.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from types import MappingProxyType
from typing import Any, TypeVar

from cobench.planning import Mode
from cobench.scenarios.config import HAND_SOURCES
from cobench.scenarios.registry import REGISTRY
from cobench.validation import is_finite_number

SIGNIFICANCE = 0.05
"""An effect whose adjusted p is below this is marked in the table and filled in the plot."""

_T = TypeVar("_T")


class Better(StrEnum):
    """Which direction of a metric is the good one."""

    LOWER = "lower"
    HIGHER = "higher"


class Agent(StrEnum):
    """Who did an activity of the timeline."""

    HUMAN = "human"
    ROBOT = "robot"


class Lane(StrEnum):
    """The timeline's rows, top to bottom."""

    HUMAN = "human"
    LEFT_ARM = "left_arm"
    RIGHT_ARM = "right_arm"


@dataclass(frozen=True, slots=True)
class Metric:
    """One measured quantity: ``name`` keys the summaries, ``label`` and ``unit`` are shown,
    ``better`` says which way is good (``None``: neither)."""

    name: str
    label: str
    unit: str
    better: Better | None


@dataclass(frozen=True, slots=True)
class Estimate:
    """A policy's mean of a metric with its interval, over the ``n`` episodes with a value."""

    mean: float
    low: float
    high: float
    n: int


@dataclass(frozen=True, slots=True)
class Effect:
    """The reference minus a policy, paired by episode, with its interval, over ``n`` pairs;
    ``p_adjusted`` is corrected for the study's many comparisons."""

    difference: float
    low: float
    high: float
    n: int
    p_value: float
    p_adjusted: float

    @property
    def significant(self) -> bool:
        """Whether the adjusted p is below :data:`SIGNIFICANCE`."""
        return self.p_adjusted < SIGNIFICANCE


@dataclass(frozen=True, slots=True)
class Activity:
    """One bar of the timeline: who did what, on which lane, from ``start`` to ``end`` (s)."""

    agent: Agent
    lane: Lane
    start: float
    end: float
    label: str


@dataclass(frozen=True, slots=True)
class Timeline:
    """One episode (``seed``) under one policy, from 0 to ``horizon`` seconds."""

    policy: str
    seed: int
    horizon: float
    activities: tuple[Activity, ...]


@dataclass(frozen=True, slots=True)
class ModeResults:
    """One mode's part of a study.

    Attributes:
        mode, scenario: the robot's mode and the scenario played in it.
        reference: the policy every other one is compared against (one of ``policies``).
        policies: every policy, in the order of rows and plots.
        metrics: what was measured, in the order of columns and panels.
        summary: policy -> metric name -> its estimate (``None``: no value).
        effects: policy other than the reference -> metric name -> the paired effect.
        values: policy -> metric name -> one value per episode (``None``: none that episode).
        timeline: one episode's activities, or ``None``.
        findings: sentences that say what the numbers show.
    """

    mode: Mode
    scenario: str
    reference: str
    policies: tuple[str, ...]
    metrics: tuple[Metric, ...]
    summary: Mapping[str, Mapping[str, Estimate | None]]
    effects: Mapping[str, Mapping[str, Effect | None]]
    values: Mapping[str, Mapping[str, tuple[float | None, ...]]]
    timeline: Timeline | None
    findings: tuple[str, ...]
    participants: Participants | None = None

    @property
    def compared(self) -> tuple[str, ...]:
        """The policies other than the reference, in order."""
        return tuple(policy for policy in self.policies if policy != self.reference)


@dataclass(frozen=True, slots=True)
class Study:
    """A whole study: what produced it and one :class:`ModeResults` per mode."""

    title: str
    command: str
    episodes: int
    seed: int
    hand: str
    notes: tuple[str, ...]
    modes: tuple[ModeResults, ...]


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _at(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def _record(value: object, path: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping) or not all(isinstance(key, str) for key in value):
        raise ValueError(
            f"{path or 'study'} must be an object (a mapping with string keys), got {_shown(value)}"
        )
    return value


def _field(record: Mapping[str, Any], path: str, key: str) -> Any:
    if key not in record:
        raise ValueError(f"{_at(path, key)} is missing")
    return record[key]


def _items(value: object, path: str) -> Sequence[Any]:
    if not isinstance(value, list | tuple):
        raise ValueError(f"{path} must be a list, got {_shown(value)}")
    return value


def _text(value: object, path: str, *, empty: bool = True) -> str:
    if not isinstance(value, str) or not (empty or value.strip()):
        kind = "a string" if empty else "a non-empty string"
        raise ValueError(f"{path} must be {kind}, got {_shown(value)}")
    return value


def _texts(value: object, path: str) -> tuple[str, ...]:
    return tuple(_text(item, _at(path, i)) for i, item in enumerate(_items(value, path)))


def _integer(value: object, path: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{path} must be an int >= {minimum}, got {_shown(value)}")
    return value


def _number(value: object, path: str, low: float = -math.inf, high: float = math.inf) -> float:
    if not is_finite_number(value) or not low <= value <= high:
        bounds = "" if math.isinf(low) else f" in [{low:g}, {high:g}]"
        raise ValueError(f"{path} must be a finite number{bounds}, got {_shown(value)}")
    return float(value)


def _choice(value: object, path: str, options: Iterable[str]) -> str:
    allowed = list(options)
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{path} must be one of {'|'.join(allowed)}, got {_shown(value)}")
    return value


def _keyed(value: object, path: str, keys: Sequence[str], what: str) -> Mapping[str, Any]:
    """An object with exactly one entry per key (``what`` names the keys in the message)."""
    record = _record(value, path)
    expected = f"{path} must have one entry per {what} ({', '.join(keys)})"
    for key in keys:
        if key not in record:
            raise ValueError(f"{_at(path, key)} is missing: {expected}")
    for key in record:
        if key not in keys:
            raise ValueError(f"{_at(path, key)} is unexpected: {expected}")
    return record


def _optional(value: object, path: str, read: Callable[[object, str], _T]) -> _T | None:
    return None if value is None else read(value, path)


def _names(value: object, path: str) -> tuple[str, ...]:
    names = tuple(
        _text(item, _at(path, i), empty=False) for i, item in enumerate(_items(value, path))
    )
    for i, name in enumerate(names):
        if name in names[:i]:
            raise ValueError(f"{_at(path, i)} repeats {name!r}; expected each once")
    return names


def _interval(record: Mapping[str, Any], path: str, centre: str) -> tuple[float, float, float]:
    middle, low, high = (
        _number(_field(record, path, key), _at(path, key)) for key in (centre, "low", "high")
    )
    if low > high:
        raise ValueError(f"{path}: low must be <= high, got low={low!r}, high={high!r}")
    return middle, low, high


def _count(record: Mapping[str, Any], path: str, episodes: int) -> int:
    n = _integer(_field(record, path, "n"), _at(path, "n"), 0)
    if n > episodes:
        raise ValueError(f"{_at(path, 'n')} must be <= episodes ({episodes}), got {n}")
    return n


def _estimate(value: object, path: str, episodes: int) -> Estimate:
    record = _record(value, path)
    mean, low, high = _interval(record, path, "mean")
    return Estimate(mean, low, high, _count(record, path, episodes))


def _effect(value: object, path: str, episodes: int) -> Effect:
    record = _record(value, path)
    difference, low, high = _interval(record, path, "difference")
    p_value, p_adjusted = (
        _number(_field(record, path, key), _at(path, key), 0.0, 1.0)
        for key in ("p_value", "p_adjusted")
    )
    return Effect(difference, low, high, _count(record, path, episodes), p_value, p_adjusted)


def _metric(value: object, path: str) -> Metric:
    record = _record(value, path)
    better = _field(record, path, "better")
    return Metric(
        name=_text(_field(record, path, "name"), _at(path, "name"), empty=False),
        label=_text(_field(record, path, "label"), _at(path, "label"), empty=False),
        unit=_text(_field(record, path, "unit"), _at(path, "unit")),
        better=None if better is None else Better(_choice(better, _at(path, "better"), Better)),
    )


def _per_policy_metric(
    value: object,
    path: str,
    policies: Sequence[str],
    metrics: Sequence[Metric],
    read: Callable[[object, str], _T],
) -> Mapping[str, Mapping[str, _T]]:
    """policy -> metric name -> ``read`` of the entry, every policy and metric present."""
    names = [metric.name for metric in metrics]
    outer = _keyed(value, path, policies, "policy")
    table: dict[str, Mapping[str, _T]] = {}
    for policy in policies:
        where = _at(path, policy)
        inner = _keyed(outer[policy], where, names, "metric")
        table[policy] = MappingProxyType({n: read(inner[n], _at(where, n)) for n in names})
    return MappingProxyType(table)


def _episode_values(value: object, path: str, episodes: int) -> tuple[float | None, ...]:
    items = _items(value, path)
    if len(items) != episodes:
        raise ValueError(f"{path} must have one value per episode ({episodes}), got {len(items)}")
    return tuple(_optional(item, _at(path, i), _number) for i, item in enumerate(items))


def _activity(value: object, path: str, horizon: float) -> Activity:
    record = _record(value, path)
    start, end = (
        _number(_field(record, path, key), _at(path, key), 0.0, horizon) for key in ("start", "end")
    )
    if start > end:
        raise ValueError(f"{path}: start must be <= end, got start={start!r}, end={end!r}")
    return Activity(
        agent=Agent(_choice(_field(record, path, "agent"), _at(path, "agent"), Agent)),
        lane=Lane(_choice(_field(record, path, "lane"), _at(path, "lane"), Lane)),
        start=start,
        end=end,
        label=_text(_field(record, path, "label"), _at(path, "label")),
    )


def _timeline(value: object, path: str, policies: Sequence[str]) -> Timeline:
    record = _record(value, path)
    horizon = _number(_field(record, path, "horizon"), _at(path, "horizon"))
    if horizon <= 0:
        raise ValueError(f"{_at(path, 'horizon')} must be > 0, got {horizon!r}")
    where = _at(path, "activities")
    activities = _items(_field(record, path, "activities"), where)
    return Timeline(
        policy=_choice(_field(record, path, "policy"), _at(path, "policy"), policies),
        seed=_integer(_field(record, path, "seed"), _at(path, "seed"), 0),
        horizon=horizon,
        activities=tuple(_activity(a, _at(where, i), horizon) for i, a in enumerate(activities)),
    )


def _mode_results(value: object, path: str, episodes: int) -> ModeResults:
    record = _record(value, path)
    mode = Mode(_choice(_field(record, path, "mode"), _at(path, "mode"), Mode))
    scenario = _choice(_field(record, path, "scenario"), _at(path, "scenario"), REGISTRY)
    if REGISTRY[scenario].mode != mode:
        raise ValueError(
            f"{_at(path, 'scenario')}: {scenario} plays the robot in "
            f"{REGISTRY[scenario].mode} mode, not {mode}"
        )
    policies = _names(_field(record, path, "policies"), _at(path, "policies"))
    if not policies:
        raise ValueError(f"{_at(path, 'policies')} must name at least the reference policy")
    reference = _choice(_field(record, path, "reference"), _at(path, "reference"), policies)
    where = _at(path, "metrics")
    items = _items(_field(record, path, "metrics"), where)
    metrics = tuple(_metric(item, _at(where, i)) for i, item in enumerate(items))
    if not metrics:
        raise ValueError(f"{where} must name at least one metric, got []")
    _names([metric.name for metric in metrics], where)

    def estimate(value: object, where: str) -> Estimate | None:
        return None if value is None else _estimate(value, where, episodes)

    def effect(value: object, where: str) -> Effect | None:
        return None if value is None else _effect(value, where, episodes)

    def per_episode(value: object, where: str) -> tuple[float | None, ...]:
        return _episode_values(value, where, episodes)

    def timeline(value: object, where: str) -> Timeline:
        return _timeline(value, where, policies)

    def table(
        key: str, rows: Sequence[str], read: Callable[[object, str], _T]
    ) -> Mapping[str, Mapping[str, _T]]:
        return _per_policy_metric(_field(record, path, key), _at(path, key), rows, metrics, read)

    compared = [policy for policy in policies if policy != reference]
    return ModeResults(
        mode=mode,
        scenario=scenario,
        reference=reference,
        policies=policies,
        metrics=metrics,
        summary=table("summary", policies, estimate),
        effects=table("effects", compared, effect),
        values=table("values", policies, per_episode),
        timeline=_optional(_field(record, path, "timeline"), _at(path, "timeline"), timeline),
        findings=_texts(_field(record, path, "findings"), _at(path, "findings")),
        participants=_optional(
            record.get("participants"),
            _at(path, "participants"),
            lambda v, w: _participants(v, w, metrics),
        ),
    )


@dataclass(frozen=True, slots=True)
class Participants:
    """A study's participants at the browser in one mode: their own population.

    Attributes:
        sessions: how many sessions were kept.
        ids: the participants' anonymous ids.
        summary: metric name -> its estimate over the sessions (``None``: no value).
    """

    sessions: int
    ids: tuple[str, ...]
    summary: Mapping[str, Estimate | None]


def _participants(value: object, path: str, metrics: Sequence[Metric]) -> Participants:
    record = _record(value, path)
    sessions = _integer(_field(record, path, "sessions"), _at(path, "sessions"), 1)
    ids = _texts(_field(record, path, "participants"), _at(path, "participants"))
    where = _at(path, "summary")
    summary = _record(_field(record, path, "summary"), where)
    estimates = {
        m.name: _optional(
            summary.get(m.name),
            _at(where, m.name),
            lambda v, w: _estimate(v, w, sessions),
        )
        for m in metrics
    }
    return Participants(sessions, ids, estimates)


def parse_study(study: Mapping[str, Any]) -> Study:
    """Read and check a study dict (the shape
    :func:`cobench.apps.experiments.report.render_report` documents).

    Raises:
        ValueError: a key is missing, unexpected (a policy or metric not declared) or of the
            wrong type or value; the message starts with the path into the dict
            (``modes[1].summary.social``) and says what was expected.
    """
    record = _record(study, "")
    episodes = _integer(_field(record, "", "episodes"), "episodes", 1)
    modes = _items(_field(record, "", "modes"), "modes")
    if not modes:
        raise ValueError("modes must hold at least one mode, got []")
    return Study(
        title=_text(_field(record, "", "title"), "title", empty=False),
        command=_text(_field(record, "", "command"), "command", empty=False),
        episodes=episodes,
        seed=_integer(_field(record, "", "seed"), "seed", 0),
        hand=_choice(_field(record, "", "hand"), "hand", HAND_SOURCES),
        notes=_texts(_field(record, "", "notes"), "notes"),
        modes=tuple(_mode_results(m, _at("modes", i), episodes) for i, m in enumerate(modes)),
    )
