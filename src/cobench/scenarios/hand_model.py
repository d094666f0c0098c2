"""The tracker's measured behaviour as a model: :class:`HandModelFit`, fitted from
``cobench eval tracker`` frames by :func:`fit_hand_model`, kept in a JSON file (the shipped
fit is ``cobench/data/hand_model.json``; docs/hand-sensing.md gives its numbers and the
command that made it), and read by :class:`~cobench.scenarios.hand_sensing.ModelHandSensor`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from cobench.validation import finite_at_least, is_finite_number, positive

if TYPE_CHECKING:
    from cobench.perception import CropBox


FloatArray = NDArray[np.float64]
Triple = tuple[float, float, float]

FIT_FORMAT = 1
"""Version of the hand model file's layout."""


def pipeline_latency(rate: float, processing: float) -> float:
    """The default latency (s): one frame period at ``rate`` plus ``processing``."""
    return 1.0 / rate + processing


# -- the tracker's measured behaviour, and its fit -------------------------------------------


@dataclass(frozen=True, slots=True)
class HandMeasurement:
    """One measured frame of the tracker against the truth (what :func:`fit_hand_model` reads).

    Attributes:
        sequence: the run the frame belongs to; a sequence's frames are consecutive, in time
            order, at one frame rate (misses run on within a sequence, never across).
        t: the frame's capture time (s).
        truth: the hand's true centre (world, m), or None when no hand is in the scene.
        detected: the tracker's estimate (world, m), or None when it missed.
        processing: seconds the tracker took on the frame (wall clock).
    """

    sequence: str
    t: float
    truth: Triple | None
    detected: Triple | None
    processing: float


@dataclass(frozen=True, slots=True)
class HandModelFit:
    """The tracker's behaviour as :class:`ModelHandSensor` plays it, fitted from frames.

    Attributes:
        frame_period: seconds between the measured frames.
        frames: measured frames with the hand in the tracker's view (the fit's sample).
        detected: of those, the frames the tracker gave an estimate in.
        error_mean, error_std: per axis (x, y, z), estimate minus truth (m): bias and spread.
        error_correlation_time: per axis (s): the error is a first-order autoregressive
            process whose correlation decays as ``exp(-dt / time)`` (0: independent frames).
        miss_probability: fraction of ``frames`` missed.
        miss_burst: mean length of a run of missed frames (frames at ``frame_period``; 1 when
            none was missed).
        processing: the tracker's median time per frame (s): the latency's processing part.
        sequences: names of the measured runs.
        command: what produced the measurements.
    """

    frame_period: float
    frames: int
    detected: int
    error_mean: Triple
    error_std: Triple
    error_correlation_time: Triple
    miss_probability: float
    miss_burst: float
    processing: float
    sequences: tuple[str, ...] = ()
    command: str = ""

    def __post_init__(self) -> None:
        owner = "HandModelFit"
        positive(owner, "frame_period", self.frame_period)
        for name in ("frames", "detected"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
                raise ValueError(f"{owner}.{name} must be a whole number >= 0, got {value!r}")
        if self.frames < 1 or self.detected > self.frames:
            raise ValueError(
                f"{owner} needs 1 <= frames and detected <= frames, got frames={self.frames!r}, "
                f"detected={self.detected!r}"
            )
        for name, low in (
            ("error_mean", -math.inf),
            ("error_std", 0.0),
            ("error_correlation_time", 0.0),
        ):
            value = getattr(self, name)
            if not (
                isinstance(value, tuple)
                and len(value) == 3
                and all(is_finite_number(v) and v >= low for v in value)
            ):
                bound = "" if low == -math.inf else f" >= {low}"
                raise ValueError(
                    f"{owner}.{name} must be three finite numbers{bound} (x, y, z), got {value!r}"
                )
        p = finite_at_least(owner, "miss_probability", self.miss_probability, 0.0)
        if not p < 1.0:
            raise ValueError(f"{owner}.miss_probability must be < 1, got {p!r}")
        finite_at_least(owner, "miss_burst", self.miss_burst, 1.0)
        finite_at_least(owner, "processing", self.processing, 0.0)

    @property
    def latency(self) -> float:
        """Capture to delivery (s) at the measured frame rate (:func:`pipeline_latency`)."""
        return pipeline_latency(1.0 / self.frame_period, self.processing)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (``save_hand_model``)."""
        return {"format": FIT_FORMAT, **asdict(self)}

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "hand model") -> HandModelFit:
        """From :meth:`to_dict`'s form; ``ValueError`` naming ``source`` and the field when
        something is missing, unknown or out of range."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{source}: expected a JSON object, got {type(data).__name__}")
        if data.get("format") != FIT_FORMAT:
            raise ValueError(f"{source}: format must be {FIT_FORMAT}, got {data.get('format')!r}")
        names = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - names - {"format"})
        missing = sorted(n for n in names - set(data) if n not in ("sequences", "command"))
        if unknown or missing:
            raise ValueError(f"{source}: unknown fields {unknown}, missing fields {missing}")
        values = dict(data)
        values.pop("format")
        for name in ("error_mean", "error_std", "error_correlation_time", "sequences"):
            if isinstance(values.get(name), list):
                values[name] = tuple(values[name])
        try:
            return cls(**values)
        except (TypeError, ValueError) as error:
            raise ValueError(f"{source}: {error}") from None


def save_hand_model(fit: HandModelFit, path: str | Path) -> None:
    """Write ``fit`` as JSON to ``path``."""
    Path(path).write_text(json.dumps(fit.to_dict(), indent=2) + "\n", encoding="utf-8")


def load_hand_model(path: str | Path | None = None) -> HandModelFit:
    """The fit in ``path`` (JSON), or the shipped one (``cobench/data/hand_model.json``)."""
    if path is None:
        return _shipped_fit()
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as error:
        raise ValueError(f"cannot read the hand model {source}: {error}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"{source} is not JSON: {error}") from None
    return HandModelFit.from_dict(data, source=source)


@cache
def _shipped_fit() -> HandModelFit:
    entry = resources.files("cobench.data").joinpath("hand_model.json")
    return HandModelFit.from_dict(json.loads(entry.read_text(encoding="utf-8")), source=str(entry))


def fit_hand_model(
    measurements: Sequence[HandMeasurement], *, crop: CropBox | None = None
) -> HandModelFit:
    """Fit the tracker's error, dropout and processing time to ``measurements``.

    Only frames with the hand inside ``crop`` count (default: the tracker's workspace box,
    ``TrackerParams().crop``); out of it the tracker cannot see the hand, and the model misses
    there by rule. The error statistics are over the detected frames; the correlation time
    from the lag-one autocorrelation of consecutive detected frames of a sequence; the miss
    bursts are runs of missed frames within a sequence. ``ValueError`` when no frame has the
    hand in view or none was detected.
    """
    if crop is None:
        from cobench.perception import TrackerParams

        crop = TrackerParams().crop
    bounds = np.asarray(crop.bounds(), dtype=np.float64).reshape(3, 2)
    runs: dict[str, list[HandMeasurement]] = {}
    for m in measurements:
        runs.setdefault(m.sequence, []).append(m)
    errors: list[FloatArray] = []
    pairs: list[tuple[FloatArray, FloatArray]] = []
    steps: list[float] = []
    bursts: list[int] = []
    frames = 0
    for run in runs.values():
        previous: FloatArray | None = None
        burst = 0
        for before, m in zip([None, *run[:-1]], run, strict=True):
            if before is not None:
                steps.append(m.t - before.t)
            if m.truth is None or not inside_box(m.truth, bounds):
                previous, burst = None, _close_burst(bursts, burst)
                continue
            frames += 1
            if m.detected is None:
                previous, burst = None, burst + 1
                continue
            burst = _close_burst(bursts, burst)
            error = np.subtract(m.detected, m.truth, dtype=np.float64)
            errors.append(error)
            if previous is not None:
                pairs.append((previous, error))
            previous = error
        _close_burst(bursts, burst)
    if frames == 0 or not errors:
        raise ValueError(
            f"cannot fit the hand model: {frames} frames with the hand in view, "
            f"{len(errors)} of them detected (need at least one of each)"
        )
    period = round(float(np.median(steps)), 6) if steps else math.nan  # to the microsecond
    if not (math.isfinite(period) and period > 0):
        raise ValueError("cannot fit the hand model: the frames' times give no frame period")
    table = np.array(errors)
    mean, std = table.mean(axis=0), table.std(axis=0)
    correlation = _correlation_times(pairs, mean, period)
    return HandModelFit(
        frame_period=period,
        frames=frames,
        detected=len(errors),
        error_mean=as_triple(mean),
        error_std=as_triple(std),
        error_correlation_time=correlation,
        miss_probability=(frames - len(errors)) / frames,
        miss_burst=float(np.mean(bursts)) if bursts else 1.0,
        processing=float(np.median([m.processing for m in measurements])),
        sequences=tuple(runs),
    )


def inside_box(point: Triple, bounds: FloatArray) -> bool:
    """Whether ``point`` lies in the (3, 2) ``bounds`` (the tracker's workspace box)."""
    return all(bounds[k, 0] <= point[k] <= bounds[k, 1] for k in range(3))


def _close_burst(bursts: list[int], burst: int) -> int:
    """Record a finished run of misses (if any); the new run's length (0)."""
    if burst:
        bursts.append(burst)
    return 0


def _correlation_times(
    pairs: list[tuple[FloatArray, FloatArray]], mean: FloatArray, period: float
) -> Triple:
    """Per axis, ``-period / ln(rho)``, rho the lag-one autocorrelation of the errors about
    ``mean`` (0 where rho <= 0 or the error never varies)."""
    if not pairs:
        return (0.0, 0.0, 0.0)
    a = np.array([p[0] for p in pairs]) - mean
    b = np.array([p[1] for p in pairs]) - mean
    times = []
    for k in range(3):
        scale = math.sqrt(float(np.sum(a[:, k] ** 2) * np.sum(b[:, k] ** 2)))
        rho = float(np.sum(a[:, k] * b[:, k])) / scale if scale > 0 else 0.0
        times.append(-period / math.log(min(rho, 1.0 - 1e-12)) if rho > 0 else 0.0)
    return (times[0], times[1], times[2])


def as_triple(v: Sequence[float] | FloatArray) -> Triple:
    """``v``'s first three values as plain floats."""
    return (float(v[0]), float(v[1]), float(v[2]))


# -- the sensors ------------------------------------------------------------------------------
