"""Where an episode's hand samples come from: the real tracker on rendered frames, or its model.

The robot's social force needs the human's hand. Two sources behind one :class:`HandSensor`
protocol, both polled every control tick with the simulated time and both returning the
samples *delivered* then (captured one pipeline latency earlier; a miss delivers nothing):

- :class:`TrackerHandSensor` (``HandSource.TRACKER``): the virtual Kinect on the workbench
  renders an RGB-D frame (640x480, the Kinect's own resolution: a smaller render would
  starve the tracker's point thresholds), it becomes the world-frame point cloud
  ``HandTracker`` reads, and the tracker's estimate is delivered. Its misses and errors are
  the tracker's own: the glove seen past the arms, or not at all.
  A frame costs 25 to 30 ms of CPU on the 2-core dev machine (the render 15 ms, depth noise
  and cloud 6 ms, tracking 1.5 ms), so the default is 15 frames a second: about 0.45 s a
  simulated second, some eight times what a whole episode costs without it
  (``benchmarks/bench_hand_in_loop.py``).
- :class:`ModelHandSensor` (``HandSource.MODEL``): the simulator's true hand with the
  tracker's error, dropout and latency as fitted to ``cobench eval tracker`` frames
  (:func:`fit_hand_model`; the shipped fit is ``cobench/data/hand_model.json``, see
  docs/hand-sensing.md). About 1 ms a simulated second at 15 Hz.

Timing, the same for both. Frames are captured at the first tick at or after each nominal
time ``t0 + k / rate`` (``t0`` the first poll), so the mean rate is exact and a frame is late
by less than a tick; a sample's ``stamp`` is that tick's time (the world the camera saw). It is
delivered at the first tick at or after ``stamp + latency``. The default latency is one frame
period (exposure and readout of a frame at that rate) plus the tracker's processing time
measured by the fit (``HandModelFit.processing``, about 1.5 ms): :func:`pipeline_latency`.
In simulated time nothing else takes time.

Deterministic for a seed: the tracker sensor's depth noise and the model's error and dropout
come only from the ``numpy.random.Generator`` passed in (the tracker sensor renders through
its own camera on the bench's model, so the bench's camera and its noise are not touched),
and the renderer draws the same frame for the same world (Mesa's CPU renderer does).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from cobench.scenarios.hand_model import (
    HandModelFit,
    as_triple,
    inside_box,
    load_hand_model,
    pipeline_latency,
)
from cobench.scene import layout
from cobench.validation import finite, is_finite_number

if TYPE_CHECKING:  # the tracker (numba) and the simulator (MuJoCo) load when a sensor is made
    from cobench.perception import TrackerParams
    from cobench.sim.workbench import Workbench

FloatArray = NDArray[np.float64]
Triple = tuple[float, float, float]

DEFAULT_RATE = 15.0
"""Frames a second of both sensors unless told: what the CPU render affords (see above)."""

RATE_RANGE = (1.0, 60.0)
"""The rates a sensor accepts (frames a second)."""

_EPS = 1e-9
"""Slack (s) on comparisons of tick times, which are sums of 10 ms steps."""


class HandSource(StrEnum):
    """Which sensor an episode's hand samples come from."""

    TRACKER = "tracker"
    MODEL = "model"


@dataclass(frozen=True, slots=True, eq=False)
class HandSample:
    """One hand estimate: ``stamp`` the capture time (sim s: when the camera saw the hand),
    ``position`` (3,) in the world frame (m, read-only). Equal when both fields are."""

    stamp: float
    position: FloatArray

    def __post_init__(self) -> None:
        position = np.array(self.position, dtype=np.float64)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(f"HandSample.position must be a finite (x, y, z), got {position!r}")
        position.flags.writeable = False
        object.__setattr__(self, "position", position)
        finite("HandSample", "stamp", self.stamp)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, HandSample):
            return NotImplemented
        return self.stamp == other.stamp and bool(np.array_equal(self.position, other.position))

    __hash__ = None  # type: ignore[assignment]  # equality by value on an array


class HandSensor(Protocol):
    """A source of hand samples for an episode."""

    rate: float
    """Frames a second."""

    latency: float
    """Seconds from a frame's capture to its delivery."""

    def poll(self, t: float) -> list[HandSample]:
        """Called every control tick with the sim time (never decreasing); the samples
        delivered at ``t``, oldest first (captured earlier, after the latency). A missed
        frame delivers nothing."""
        ...

    def close(self) -> None:
        """Free what the sensor holds (a GL context); safe to call twice."""
        ...


class _FramedSensor:
    """The frame clock and the delay line both sensors share (the module's Timing): a
    subclass says what one frame gives (:meth:`_frame`)."""

    def __init__(self, rate: object, latency: object, processing: float) -> None:
        self.rate = _check_rate(rate)
        self.latency = _check_latency(latency, self.rate, processing)
        self._start: float | None = None
        self._frames = 0
        self._polled = -math.inf
        self._queue: deque[HandSample] = deque()

    def poll(self, t: float) -> list[HandSample]:
        """See :class:`HandSensor`."""
        if self._capture_due(t):
            position = self._frame(t)
            if position is not None:
                self._queue.append(HandSample(t, position))
        out = []
        while self._queue and self._queue[0].stamp + self.latency <= t + _EPS:
            out.append(self._queue.popleft())
        return out

    def _frame(self, t: float) -> FloatArray | None:
        """The hand seen in the frame captured at ``t``, or None when it is missed."""
        raise NotImplementedError

    def _capture_due(self, t: float) -> bool:
        """Whether a frame is captured at tick ``t`` (``ValueError`` if time went back)."""
        if not is_finite_number(t):
            raise ValueError(f"poll time must be a finite number of seconds, got {t!r}")
        if t < self._polled:
            raise ValueError(f"poll time {t!r} is before the previous poll ({self._polled!r})")
        self._polled = t
        if self._start is None:
            self._start = t
        if t + _EPS < self._start + self._frames / self.rate:
            return False
        # the next nominal time after t (a tick longer than a frame period skips frames)
        self._frames = math.floor((t + _EPS - self._start) * self.rate) + 1
        return True


def _check_rate(rate: object) -> float:
    low, high = RATE_RANGE
    if not (is_finite_number(rate) and low <= rate <= high):
        raise ValueError(f"rate must be {low:g} to {high:g} frames a second, got {rate!r}")
    return float(rate)


def _check_latency(latency: object, rate: float, processing: float) -> float:
    if latency is None:
        return pipeline_latency(rate, processing)
    if not (is_finite_number(latency) and latency >= 0):
        raise ValueError(f"latency must be a finite number of seconds >= 0, got {latency!r}")
    return float(latency)


class TrackerHandSensor(_FramedSensor):
    """The hand tracker in the loop: render, cloud, track, deliver after the latency.

    Args:
        bench: the workbench whose Kinect films the hand; the sensor renders through a camera
            of its own on the bench's model (free it with :meth:`close`).
        rng: the depth noise (the bench's ``camera_noise`` scale).
        rate: frames a second, in ``RATE_RANGE`` (default ``DEFAULT_RATE``).
        latency: capture to delivery (s, >= 0; default one frame period plus the fitted
            processing time, :func:`pipeline_latency`).
        params: the tracker's (default: its defaults told where the Kinect is).
    """

    def __init__(
        self,
        bench: Workbench,
        rng: np.random.Generator,
        *,
        rate: float = DEFAULT_RATE,
        latency: float | None = None,
        params: TrackerParams | None = None,
    ) -> None:
        from cobench.perception import HandTracker, TrackerParams
        from cobench.sim.camera import RgbdCamera

        super().__init__(rate, latency, load_hand_model().processing)
        if params is None:
            params = TrackerParams(viewpoint=layout.KINECT_POSITION)
        if not isinstance(params, TrackerParams):
            raise ValueError(f"params must be a TrackerParams, got {type(params).__name__}")
        self.tracker = HandTracker(params)
        self._camera: RgbdCamera | None = RgbdCamera(
            bench.model, bench.data, "kinect", rng, bench.camera_noise
        )

    def poll(self, t: float) -> list[HandSample]:
        """See :class:`HandSensor`; renders and tracks a frame when one is due."""
        if self._camera is None:
            raise ValueError("the tracker sensor is closed")
        return super().poll(t)

    def _frame(self, t: float) -> FloatArray | None:
        assert self._camera is not None
        detection = self.tracker.update(self._camera.capture())
        return None if detection is None else detection.position

    def close(self) -> None:
        """Free the camera's GL context."""
        if self._camera is not None:
            self._camera.close()
            self._camera = None


class ModelHandSensor(_FramedSensor):
    """The fitted stand-in for the tracker: the true hand plus the fit's error and misses.

    Per frame: the error follows, per axis, a first-order autoregressive process with the
    fit's mean, spread and correlation time (at the frame's real spacing). Misses follow a
    two-state Markov chain that, at the fit's frame period, misses ``miss_probability`` of the
    frames in runs of ``miss_burst`` on average, and is the same chain in continuous time at
    any other rate; runs shorter than ``1 / (1 - miss_probability)`` frames are taken as
    independent misses. A hand outside the tracker's workspace box is always missed, as the
    tracker cannot see it. The model does not know about occlusion by the arms beyond the fit's
    average, nor that the tracker's error grows with the hand's speed (its filter lags).

    Args:
        bench: the workbench whose hand is sensed (read, never changed).
        rng: the error and the misses.
        rate: frames a second, in ``RATE_RANGE`` (default ``DEFAULT_RATE``).
        latency: capture to delivery (s, >= 0; default :func:`pipeline_latency` with the
            fit's processing time).
        fit: the tracker's behaviour (default: the shipped fit, ``load_hand_model()``).
    """

    def __init__(
        self,
        bench: Workbench,
        rng: np.random.Generator,
        *,
        rate: float = DEFAULT_RATE,
        latency: float | None = None,
        fit: HandModelFit | None = None,
    ) -> None:
        from cobench.perception import TrackerParams

        if fit is None:
            fit = load_hand_model()
        if not isinstance(fit, HandModelFit):
            raise ValueError(f"fit must be a HandModelFit, got {type(fit).__name__}")
        super().__init__(rate, latency, fit.processing)
        self.fit = fit
        self._bench = bench
        self._rng = rng
        self._bounds = np.asarray(TrackerParams().crop.bounds(), dtype=np.float64).reshape(3, 2)
        self._mean = np.array(fit.error_mean)
        self._std = np.array(fit.error_std)
        self._tau = np.array(fit.error_correlation_time)
        p = fit.miss_probability
        leave = 1.0 / fit.miss_burst  # P(miss -> hit) per fitted frame
        enter = p * leave / (1.0 - p)  # P(hit -> miss), so that a fraction p is missed
        self._decay = max(0.0, 1.0 - enter - leave)  # the chain's memory per fitted frame
        self._error: FloatArray | None = None
        self._missing = False
        self._last: float | None = None

    def _frame(self, t: float) -> FloatArray | None:
        truth = self._bench.hand_position()
        missed = self._advance(t)
        if missed or not inside_box(as_triple(truth), self._bounds):
            return None
        assert self._error is not None
        return truth + self._error

    def _advance(self, t: float) -> bool:
        """The error and the miss state at frame time ``t``; whether the frame is missed.
        Draws the same numbers every frame, so the sequence depends on the seed alone."""
        draws = self._rng.standard_normal(3)
        chance = float(self._rng.random())
        p = self.fit.miss_probability
        if self._error is None or self._last is None:
            self._error = self._mean + self._std * draws
            self._missing = chance < p
        else:
            dt = t - self._last
            rho = np.zeros(3)
            live = self._tau > 0
            rho[live] = np.exp(-dt / self._tau[live])
            self._error = (
                self._mean
                + rho * (self._error - self._mean)
                + np.sqrt(1.0 - rho**2) * self._std * draws
            )
            memory = self._decay ** (dt / self.fit.frame_period) if self._decay > 0 else 0.0
            stay = p + (1.0 - p) * memory if self._missing else p * (1.0 - memory)
            self._missing = chance < stay
        self._last = t
        return self._missing

    def close(self) -> None:
        """Nothing to free."""


_OPTIONS: dict[HandSource, tuple[str, ...]] = {
    HandSource.TRACKER: ("rate", "latency", "params"),
    HandSource.MODEL: ("rate", "latency", "fit"),
}


def hand_sensor(
    source: HandSource | str,
    bench: Workbench,
    rng: np.random.Generator,
    **options: Any,
) -> HandSensor:
    """The sensor of ``source`` on ``bench``. Options: ``rate`` and ``latency`` for both,
    ``params`` (``TrackerParams``) for the tracker, ``fit`` (``HandModelFit``) for the model.
    ``ValueError`` naming the option (or ``source``) when one is unknown or out of range."""
    try:
        kind = HandSource(source)
    except ValueError:
        choices = ", ".join(repr(s.value) for s in HandSource)
        raise ValueError(f"source must be one of {choices}, got {source!r}") from None
    allowed = _OPTIONS[kind]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ValueError(
            f"unknown option {unknown[0]!r} for the {kind.value} sensor; its options are "
            + ", ".join(allowed)
        )
    if kind is HandSource.TRACKER:
        return TrackerHandSensor(bench, rng, **options)
    return ModelHandSensor(bench, rng, **options)
