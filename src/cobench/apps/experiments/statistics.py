"""The statistics of a paired policy comparison: bootstrap intervals, Wilcoxon tests, Holm.

An experiment plays the same episodes (same seeds, same simulated people) under every policy,
so per metric each policy's episode values pair up with the reference policy's. This module
says, per metric, how large each policy's mean is (:func:`mean_interval`: a bootstrap
confidence interval) and how far each policy is from the reference on the same episodes
(:func:`paired_effect`: the mean paired difference with its bootstrap interval and a Wilcoxon
signed-rank test), and corrects the p-values for the number of tests (:func:`holm`);
:func:`compare` does all of it for a whole experiment.

A value is a finite number, a bool (0/1: ``completed``) or ``None`` (an episode without that
metric, such as the ``completion_time`` of an episode that did not complete), which is left
out. Intervals are BCa (bias-corrected and accelerated) where BCa is defined, else the
percentile interval of the same resamples. Every function is pure: the bootstrap draws from
the ``numpy.random.Generator`` passed in, so a seed replays the numbers exactly.
"""

from __future__ import annotations

import enum
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from cobench.validation import is_finite_real


def _stats() -> Any:
    """``scipy.stats``, imported on first use: it takes about a second, which every ``cobench``
    command would otherwise pay at start (the CLI's parser imports this module)."""
    from scipy import stats  # type: ignore[import-untyped]  # scipy ships no type hints

    return stats


Value = float | bool | None
"""One episode's value of one metric: a number, a bool (0/1) or ``None`` (not measured)."""

MIN_RESAMPLES = 100
"""Fewer bootstrap resamples than this give intervals too noisy to report."""


class IntervalMethod(enum.Enum):
    """How an interval's bounds were found."""

    BCA = "BCa"
    """Bias-corrected and accelerated bootstrap."""
    PERCENTILE = "percentile"
    """Percentile bootstrap: BCa was undefined on these values (a degenerate jackknife)."""
    POINT = "point"
    """One value, or all values equal: the interval is the point itself, nothing to resample."""


@dataclass(frozen=True, slots=True)
class Interval:
    """A mean and its confidence interval.

    Attributes:
        mean: the mean of the values used.
        low, high: the interval's bounds (``low <= high``).
        n: how many values were used (``None`` entries left out).
        level: the confidence level, e.g. 0.95.
        method: how the bounds were found.
    """

    mean: float
    low: float
    high: float
    n: int
    level: float
    method: IntervalMethod

    def to_dict(self) -> dict[str, Any]:
        """The interval as JSON-able values (the method by its name, e.g. ``"BCa"``)."""
        return _fields_dict(self)


@dataclass(frozen=True, slots=True)
class PairedEffect:
    """How a policy differs from the reference on the same episodes.

    Attributes:
        n: how many pairs were used (pairs with ``None`` on either side left out).
        difference: the mean over pairs of ``reference - other``.
        low, high: the bootstrap confidence interval of ``difference``.
        statistic: the Wilcoxon signed-rank statistic (scipy's two-sided ``min(W+, W-)``).
        p_value: its two-sided p-value.
        p_adjusted: ``p_value`` corrected for every test of a :class:`Comparison`; ``None``
            for an effect computed alone.
        level: the confidence level of the interval.
        method: how the interval's bounds were found.
    """

    n: int
    difference: float
    low: float
    high: float
    statistic: float
    p_value: float
    p_adjusted: float | None
    level: float
    method: IntervalMethod

    def to_dict(self) -> dict[str, Any]:
        """The effect as JSON-able values (the method by its name)."""
        return _fields_dict(self)


@dataclass(frozen=True, slots=True)
class Comparison:
    """Every policy's means and every other policy's paired effect, per metric.

    Attributes:
        reference: the policy the others are compared with.
        level: the confidence level of every interval.
        resamples: the bootstrap resamples behind every interval.
        summary: ``summary[policy][metric]``: the mean's interval, ``None`` if no episode
            had that metric.
        effects: ``effects[policy][metric]`` for every policy but the reference: the paired
            effect, ``None`` if no pair had that metric on both sides. Its ``p_adjusted`` is
            Holm-corrected over all the (policy, metric) tests of this comparison together.
    """

    reference: str
    level: float
    resamples: int
    summary: Mapping[str, Mapping[str, Interval | None]]
    effects: Mapping[str, Mapping[str, PairedEffect | None]]

    def to_dict(self) -> dict[str, Any]:
        """The comparison as JSON-able values (no NaN or infinity: ``allow_nan=False`` works)."""
        return {
            "reference": self.reference,
            "level": self.level,
            "resamples": self.resamples,
            "correction": "holm",
            "summary": {
                policy: {m: None if i is None else i.to_dict() for m, i in metrics.items()}
                for policy, metrics in self.summary.items()
            },
            "effects": {
                policy: {m: None if e is None else e.to_dict() for m, e in metrics.items()}
                for policy, metrics in self.effects.items()
            },
        }


def _fields_dict(record: Interval | PairedEffect) -> dict[str, Any]:
    """A result's fields by name, an enum by its value."""
    items = ((f.name, getattr(record, f.name)) for f in fields(record))
    return {name: v.value if isinstance(v, enum.Enum) else v for name, v in items}


def _check_values(name: str, values: object) -> list[float | None]:
    """``values`` as floats (bools as 0/1) and ``None``; else ``ValueError`` naming the entry."""
    if isinstance(values, str | bytes) or not isinstance(values, Sequence | np.ndarray):
        raise ValueError(f"{name} must be a sequence of values, got {type(values).__name__}")
    checked: list[float | None] = []
    for index, value in enumerate(values):
        if value is None:
            checked.append(None)
        elif isinstance(value, bool | np.bool_) or is_finite_real(value):
            checked.append(float(value))
        else:
            raise ValueError(
                f"{name}[{index}] must be a finite number, a bool or None, got {value!r}"
            )
    return checked


def _check_options(rng: object, resamples: object, level: object) -> None:
    """``ValueError`` unless ``rng`` is a Generator, ``resamples`` an int >= 100 and ``level``
    a number strictly between 0 and 1."""
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if isinstance(resamples, bool) or not isinstance(resamples, int) or resamples < MIN_RESAMPLES:
        raise ValueError(f"resamples must be an int >= {MIN_RESAMPLES}, got {resamples!r}")
    if not is_finite_real(level) or not 0.0 < level < 1.0:
        raise ValueError(f"level must be a number strictly between 0 and 1, got {level!r}")


def _bootstrap(
    sample: np.ndarray[Any, np.dtype[np.float64]],
    rng: np.random.Generator,
    resamples: int,
    level: float,
) -> tuple[float, float, float, IntervalMethod]:
    """The mean of ``sample`` and its interval: BCa, or percentile where BCa is undefined."""
    mean = float(np.mean(sample))
    if not math.isfinite(mean):
        raise ValueError("values must have a finite mean, got values too large to add up")
    if sample.size == 1 or bool(np.all(sample == sample[0])):
        return mean, mean, mean, IntervalMethod.POINT
    options: dict[str, Any] = {"confidence_level": level, "vectorized": True, "axis": -1}
    percentile = _stats().bootstrap(
        (sample,), np.mean, n_resamples=resamples, method="percentile", rng=rng, **options
    )
    low, high = percentile.confidence_interval
    method = IntervalMethod.PERCENTILE
    # BCa on the same resamples (no further draws); its jackknife can be degenerate (a
    # warning and NaN bounds), and then the percentile interval stands.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            bca = _stats().bootstrap(
                (sample,),
                np.mean,
                n_resamples=0,
                bootstrap_result=percentile,
                method="BCa",
                rng=rng,
                **options,
            )
        except (Warning, ValueError, FloatingPointError):
            pass
        else:
            if np.all(np.isfinite(bca.confidence_interval)):
                low, high = bca.confidence_interval
                method = IntervalMethod.BCA
    return mean, float(low), float(high), method


def mean_interval(
    values: Sequence[Value],
    rng: np.random.Generator,
    *,
    resamples: int = 2000,
    level: float = 0.95,
) -> Interval | None:
    """The mean of ``values`` with its bootstrap confidence interval at ``level``.

    ``None`` entries are left out and bools count as 0/1; ``None`` if nothing is left. One
    value, or all values equal, give the point itself (``low == high == mean``). Bad input
    (a non-finite number, a value of another type, ``level`` outside (0, 1), ``resamples``
    < 100) raises ``ValueError`` before anything is drawn from ``rng``.
    """
    _check_options(rng, resamples, level)
    present = [v for v in _check_values("values", values) if v is not None]
    if not present:
        return None
    mean, low, high, method = _bootstrap(np.asarray(present), rng, resamples, level)
    return Interval(mean, low, high, len(present), float(level), method)


def paired_effect(
    reference: Sequence[Value],
    other: Sequence[Value],
    rng: np.random.Generator,
    *,
    resamples: int = 2000,
    level: float = 0.95,
) -> PairedEffect | None:
    """How ``other`` differs from ``reference`` episode by episode.

    ``reference[i]`` and ``other[i]`` are the same episode under two policies; pairs with
    ``None`` on either side are left out (``None`` if no pair is left). The difference is the
    mean of ``reference[i] - other[i]``, its interval a bootstrap of those differences, and
    the test scipy's two-sided Wilcoxon signed-rank test on them (zero differences dropped,
    as Wilcoxon did). All differences zero give difference 0, interval [0, 0] and p = 1.
    ``p_adjusted`` is ``None``: :func:`compare` fills it. Unequal lengths or bad values raise
    ``ValueError`` before anything is drawn from ``rng``.
    """
    _check_options(rng, resamples, level)
    ref = _check_values("reference", reference)
    oth = _check_values("other", other)
    if len(ref) != len(oth):
        raise ValueError(
            f"reference and other must pair up episode by episode (equal lengths), "
            f"got {len(ref)} and {len(oth)} values"
        )
    pairs = zip(ref, oth, strict=True)
    differences = np.asarray([r - o for r, o in pairs if r is not None and o is not None])
    if differences.size == 0:
        return None
    difference, low, high, method = _bootstrap(differences, rng, resamples, level)
    if np.all(differences == 0.0):
        statistic, p_value = 0.0, 1.0
    else:
        test = _stats().wilcoxon(differences, zero_method="wilcox", alternative="two-sided")
        statistic, p_value = float(test.statistic), float(test.pvalue)
    return PairedEffect(
        n=int(differences.size),
        difference=difference,
        low=low,
        high=high,
        statistic=statistic,
        p_value=p_value,
        p_adjusted=None,
        level=float(level),
        method=method,
    )


def holm(p_values: Sequence[float]) -> list[float]:
    """The Holm-Bonferroni step-down correction of ``p_values``, in their order.

    With the m p-values sorted ascending, the k-th smallest (k = 1..m) becomes
    ``max over j <= k of min(1, (m - j + 1) * p_(j))``: never below the raw p-value, never
    above 1, and in the same order as the raw ones. It controls the family-wise error rate
    without assuming the tests independent. A p-value outside [0, 1] raises ``ValueError``.
    """
    if isinstance(p_values, str | bytes) or not isinstance(p_values, Sequence | np.ndarray):
        raise ValueError(f"p_values must be a sequence of numbers, got {type(p_values).__name__}")
    for index, p in enumerate(p_values):
        if not is_finite_real(p) or not 0.0 <= p <= 1.0:
            raise ValueError(f"p_values[{index}] must be a number in [0, 1], got {p!r}")
    m = len(p_values)
    adjusted = [0.0] * m
    running = 0.0
    for rank, index in enumerate(sorted(range(m), key=lambda i: float(p_values[i]))):
        running = max(running, min(1.0, (m - rank) * float(p_values[index])))
        adjusted[index] = running
    return adjusted


def compare(
    values: Mapping[str, Mapping[str, Sequence[Value]]],
    reference: str,
    rng: np.random.Generator,
    *,
    resamples: int = 2000,
    level: float = 0.95,
) -> Comparison:
    """Every policy's mean per metric, and every other policy's paired effect to ``reference``.

    ``values[policy][metric]`` holds one value per episode, the episodes in the same order
    under every policy. Every policy must have the same metrics, each with as many values as
    the reference's. The p-values are Holm-corrected over ALL the (policy, metric) tests of
    this comparison together (the family is the whole table, not one metric). The draws from
    ``rng`` follow a fixed order (every summary, then every effect, each by the order of the
    policies in ``values`` and of the reference's metrics), so the same seed and the same
    input give the same numbers. Bad input raises ``ValueError``
    before anything is drawn.
    """
    _check_options(rng, resamples, level)
    checked = _check_table(values, reference)
    metrics = list(checked[reference])
    options: dict[str, Any] = {"resamples": resamples, "level": level}
    summary = {
        policy: {m: mean_interval(columns[m], rng, **options) for m in metrics}
        for policy, columns in checked.items()
    }
    raw = [
        (policy, m, paired_effect(checked[reference][m], columns[m], rng, **options))
        for policy, columns in checked.items()
        if policy != reference
        for m in metrics
    ]
    present = [(policy, m, effect) for policy, m, effect in raw if effect is not None]
    adjusted = iter(holm([effect.p_value for _, _, effect in present]))
    effects: dict[str, dict[str, PairedEffect | None]] = {}
    for policy, m, effect in raw:
        corrected = None if effect is None else replace(effect, p_adjusted=next(adjusted))
        effects.setdefault(policy, {})[m] = corrected
    return Comparison(reference, float(level), resamples, summary, effects)


def _check_table(values: object, reference: object) -> dict[str, dict[str, list[float | None]]]:
    """``values`` checked: the reference among the policies, every policy with the
    reference's metrics, every column as long as the reference's; else ``ValueError``."""
    if not isinstance(values, Mapping) or not values:
        raise ValueError("values must be a non-empty mapping policy -> metric -> values")
    if not isinstance(reference, str) or reference not in values:
        raise ValueError(f"unknown reference policy {reference!r}, expected one of {list(values)}")
    metrics = list(values[reference]) if isinstance(values[reference], Mapping) else []
    checked: dict[str, dict[str, list[float | None]]] = {}
    for policy, columns in values.items():
        if not isinstance(policy, str) or not isinstance(columns, Mapping):
            raise ValueError(f"values[{policy!r}] must be a mapping metric -> values")
        if not all(isinstance(m, str) for m in columns):
            raise ValueError(
                f"values[{policy!r}] must name its metrics by str, got {list(columns)}"
            )
        if set(columns) != set(metrics):
            raise ValueError(
                f"policy {policy!r} must have the metrics of the reference {reference!r}: "
                f"missing {sorted(set(metrics) - set(columns))}, "
                f"unexpected {sorted(set(columns) - set(metrics))}"
            )
        checked[policy] = {
            m: _check_values(f"values[{policy!r}][{m!r}]", columns[m]) for m in metrics
        }
    for policy, columns in checked.items():
        for m, column in columns.items():
            episodes = len(checked[reference][m])
            if len(column) != episodes:
                raise ValueError(
                    f"values[{policy!r}][{m!r}] must have one value per episode, as many as "
                    f"the reference {reference!r} has ({episodes}), got {len(column)}"
                )
    return checked
