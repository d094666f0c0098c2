"""Hand sensing in the loop: the tracker on rendered frames, its fitted model, and the fit.

The tracker sensor renders the virtual Kinect on a real workbench (a few dozen 640x480 frames
in all); the model sensor and the fit are checked over many frames and several seeds.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cobench.scenarios.hand_model import (
    HandMeasurement,
    HandModelFit,
    fit_hand_model,
    load_hand_model,
    save_hand_model,
)
from cobench.scenarios.hand_paths import HandPath, Waypoint
from cobench.scenarios.hand_sensing import (
    DEFAULT_RATE,
    HandSample,
    HandSensor,
    HandSource,
    ModelHandSensor,
    TrackerHandSensor,
    hand_sensor,
)
from cobench.sim.workbench import Workbench

TICK = 0.01
HEIGHT = 0.1
AWAY = (0.0, -0.62, 0.9)
"""Off the table's near edge and high: outside the camera's workspace box."""

REACH = HandPath(
    (-0.3, -0.15),
    (Waypoint((0.1, 0.05), 1.0), Waypoint((0.25, -0.1), 0.6, hold=0.2)),
)

Delivered = list[tuple[float, HandSample]]
"""(tick it was delivered at, sample)."""


@pytest.fixture(scope="module")
def bench() -> Workbench:
    bench = Workbench(seed=0)
    yield bench  # type: ignore[misc]
    bench.close()


def on_path(path: HandPath) -> Callable[[float], tuple[float, float, float]]:
    return lambda t: (*path.position(t), HEIGHT)


def play(
    bench: Workbench,
    sensor: HandSensor,
    hand: Callable[[float], tuple[float, float, float]],
    duration: float,
) -> tuple[Delivered, dict[float, np.ndarray]]:
    """Step the bench in 10 ms ticks from a reset, the hand at ``hand(t)``, polling the sensor
    every tick as an episode does; what was delivered and the true hand at every tick."""
    delivered: Delivered = []
    truth: dict[float, np.ndarray] = {}
    start = bench.time
    for _ in range(round(duration / TICK)):
        bench.set_hand(hand(bench.time - start))
        bench.step(TICK)
        t = bench.time
        truth[t] = bench.hand_position()
        delivered.extend((t, sample) for sample in sensor.poll(t))
    return delivered, truth


def capture_ticks(ticks: list[float], rate: float) -> list[float]:
    """The ticks a sensor at ``rate`` captures at: the first tick at or after each
    ``t0 + k / rate``."""
    chosen, k = [], 0
    for t in ticks:
        if t + 1e-9 >= ticks[0] + k / rate:
            chosen.append(t)
            k = math.floor((t + 1e-9 - ticks[0]) * rate) + 1
    return chosen


def tracker(bench: Workbench, seed: int = 0, **options: object) -> HandSensor:
    bench.reset(0)
    return hand_sensor(HandSource.TRACKER, bench, np.random.default_rng(seed), **options)


# -- the tracker sensor ------------------------------------------------------------------------


def test_tracker_sensor_follows_the_hand_at_its_rate_and_latency(bench: Workbench) -> None:
    sensor = tracker(bench, rate=15)
    try:
        delivered, truth = play(bench, sensor, on_path(REACH), 1.6)
    finally:
        sensor.close()
    assert sensor.rate == 15.0
    assert sensor.latency == pytest.approx(1 / 15 + load_hand_model().processing)
    ticks = sorted(truth)
    frames = capture_ticks(ticks, 15.0)
    assert len(frames) == 24
    # every frame seen, delivered once its latency has passed (the last one not yet)
    expected = [t for t in frames if t + sensor.latency <= ticks[-1] + 1e-9]
    stamps = [s.stamp for _, s in delivered]
    assert stamps == expected
    for at, sample in delivered:
        assert sensor.latency - 1e-9 <= at - sample.stamp < sensor.latency + TICK
    # within a centimetre of the true hand in the table plane, 5 mm in height
    errors = np.array([sample.position - truth[sample.stamp] for _, sample in delivered])
    planar = np.hypot(errors[:, 0], errors[:, 1])
    assert planar.max() < 0.01, planar
    assert np.abs(errors[:, 2]).max() < 0.005, errors[:, 2]
    assert np.median(planar) < 0.006


def test_tracker_sensor_misses_a_hand_out_of_view_and_finds_it_again(bench: Workbench) -> None:
    def hand(t: float) -> tuple[float, float, float]:
        return AWAY if 0.3 <= t < 0.9 else (0.1, -0.1, HEIGHT)

    sensor = tracker(bench, rate=15)
    try:
        delivered, truth = play(bench, sensor, hand, 1.3)
    finally:
        sensor.close()
    start = min(truth) - TICK
    seen = [s.stamp - start for _, s in delivered]
    assert [t for t in seen if 0.3 < t < 0.9] == []
    assert len([t for t in seen if t < 0.3]) >= 4  # seen before it went
    back = [t for t in seen if t >= 0.9]
    assert back
    assert back[0] < 0.9 + 2 / 15 + TICK  # and again within two frames of its return


def test_tracker_sensor_is_deterministic_for_a_seed(bench: Workbench) -> None:
    runs = []
    for seed in (4, 4, 5):
        sensor = tracker(bench, seed, rate=30)
        try:
            runs.append([s for _, s in play(bench, sensor, on_path(REACH), 0.3)[0]])
        finally:
            sensor.close()
    assert len(runs[0]) >= 7
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]  # another seed's depth noise: other estimates
    assert [s.stamp for s in runs[0]] == [s.stamp for s in runs[2]]


def test_closed_tracker_sensor_refuses_to_poll(bench: Workbench) -> None:
    sensor = tracker(bench)
    sensor.close()
    sensor.close()
    with pytest.raises(ValueError, match="closed"):
        sensor.poll(0.0)


# -- the model sensor --------------------------------------------------------------------------

SYNTHETIC = HandModelFit(
    frame_period=0.03,
    frames=1000,
    detected=850,
    error_mean=(0.001, 0.004, -0.002),
    error_std=(0.003, 0.001, 0.0005),
    error_correlation_time=(0.1, 0.05, 0.0),
    miss_probability=0.15,
    miss_burst=3.0,
    processing=0.002,
)


def model_measurements(
    bench: Workbench, fit: HandModelFit, seed: int, rate: float, frames: int
) -> tuple[list[HandMeasurement], Delivered]:
    """Run a model sensor for ``frames`` frames with the hand moving on a circle, polled every
    tick (the bench is not stepped: the model only reads the hand); each captured frame as a
    measurement (missed: nothing delivered for it), and what was delivered."""
    sensor = ModelHandSensor(bench, np.random.default_rng(seed), rate=rate, fit=fit)
    truth: dict[float, tuple[float, float, float]] = {}
    delivered: Delivered = []
    for k in range(math.ceil(frames / rate / TICK) + 20):
        t = k * TICK
        hand = (0.4 * math.cos(0.7 * t), 0.2 * math.sin(0.7 * t), HEIGHT)
        bench.set_hand(hand)
        truth[t] = hand
        delivered.extend((t, sample) for sample in sensor.poll(t))
    got = {s.stamp: s.position for _, s in delivered}
    ticks = sorted(truth)
    last = ticks[-1] - sensor.latency  # later frames are not delivered yet
    measured = [
        HandMeasurement(
            "model",
            t,
            truth[t],
            tuple(got[t].tolist()) if t in got else None,  # type: ignore[arg-type]
            fit.processing,
        )
        for t in capture_ticks(ticks, rate)
        if t <= last
    ]
    return measured, delivered


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_model_sensor_reproduces_its_fit(bench: Workbench, seed: int) -> None:
    measured, delivered = model_measurements(bench, SYNTHETIC, seed, 1 / 0.03, 6000)
    refit = fit_hand_model(measured)
    assert refit.frame_period == pytest.approx(0.03)
    assert refit.frames >= 6000
    assert refit.miss_probability == pytest.approx(0.15, abs=0.035)
    assert refit.miss_burst == pytest.approx(3.0, rel=0.2)
    assert np.allclose(refit.error_mean, SYNTHETIC.error_mean, atol=0.0004)
    assert np.allclose(refit.error_std, SYNTHETIC.error_std, rtol=0.12)
    assert refit.error_correlation_time[:2] == pytest.approx((0.1, 0.05), rel=0.3)
    assert refit.error_correlation_time[2] < 0.015  # independent frames
    latency = 0.03 + 0.002
    for at, sample in delivered:
        assert latency - 1e-9 <= at - sample.stamp < latency + TICK


def test_model_sensor_keeps_its_statistics_at_another_rate(bench: Workbench) -> None:
    measured, _ = model_measurements(bench, SYNTHETIC, 3, 15.0, 6000)
    refit = fit_hand_model(measured)
    assert refit.frame_period == pytest.approx(0.07, abs=0.005)  # 60 or 70 ms: whole ticks
    assert refit.miss_probability == pytest.approx(0.15, abs=0.035)
    assert np.allclose(refit.error_mean, SYNTHETIC.error_mean, atol=0.0004)
    assert np.allclose(refit.error_std, SYNTHETIC.error_std, rtol=0.12)
    assert refit.error_correlation_time[:2] == pytest.approx((0.1, 0.05), rel=0.35)


def test_model_sensor_misses_a_hand_out_of_the_trackers_view(bench: Workbench) -> None:
    sensor = ModelHandSensor(bench, np.random.default_rng(0), fit=replace(SYNTHETIC))
    bench.set_hand(AWAY)
    assert [s for k in range(300) for s in sensor.poll(k * TICK)] == []
    bench.set_hand((0.0, 0.0, HEIGHT))
    assert [s for k in range(300, 600) for s in sensor.poll(k * TICK)] != []


def test_model_sensor_defaults_to_the_shipped_fit(bench: Workbench) -> None:
    shipped = load_hand_model()
    sensor = hand_sensor("model", bench, np.random.default_rng(0))
    assert isinstance(sensor, ModelHandSensor)
    assert sensor.fit == shipped
    assert sensor.rate == DEFAULT_RATE
    assert sensor.latency == pytest.approx(1 / DEFAULT_RATE + shipped.processing)
    # the shipped fit is the tracker's own: a few millimetres, hardly a miss, 30 ms frames
    assert shipped.frames > 1000
    assert shipped.frame_period == pytest.approx(0.03)
    assert max(abs(v) for v in shipped.error_mean) < 0.01
    assert max(shipped.error_std) < 0.01
    assert shipped.miss_probability < 0.05
    assert shipped.command.startswith("cobench eval tracker")


def test_model_sensor_is_deterministic_for_a_seed(bench: Workbench) -> None:
    def run(seed: int) -> list[HandSample]:
        return [s for _, s in model_measurements(bench, SYNTHETIC, seed, 30.0, 200)[1]]

    a, b, c = run(7), run(7), run(8)
    assert a == b
    assert a != c


# -- the fit -----------------------------------------------------------------------------------


def synthetic_measurements(
    rng: np.random.Generator, frames: int, mean: np.ndarray, std: np.ndarray, rho: np.ndarray
) -> list[HandMeasurement]:
    """AR(1) errors and a two-state chain of misses (p = 0.2, runs of 4 frames on average) at
    30 ms, written independently of the model sensor; 10 sequences."""
    leave = 1 / 4
    enter = 0.2 * leave / 0.8
    out = []
    error = mean + std * rng.standard_normal(3)
    missing = False
    for k in range(frames):
        error = mean + rho * (error - mean) + np.sqrt(1 - rho**2) * std * rng.standard_normal(3)
        missing = rng.random() < ((1 - leave) if missing else enter)
        truth = (0.3 * math.sin(k / 50), -0.1, 0.1)
        detected = None if missing else tuple((np.array(truth) + error).tolist())
        out.append(
            HandMeasurement(
                f"run {k // (frames // 10)}", 0.03 * k, truth, detected, 0.001 + k % 3 * 1e-4
            )  # type: ignore[arg-type]
        )
    return out


def test_fit_recovers_known_parameters() -> None:
    mean = np.array([0.002, -0.001, 0.003])
    std = np.array([0.004, 0.002, 0.001])
    rho = np.array([0.8, 0.5, 0.0])
    fit = fit_hand_model(synthetic_measurements(np.random.default_rng(1), 40_000, mean, std, rho))
    assert fit.frame_period == 0.03
    assert fit.frames == 40_000
    assert fit.miss_probability == pytest.approx(0.2, abs=0.015)
    assert fit.miss_burst == pytest.approx(4.0, rel=0.06)
    assert np.allclose(fit.error_mean, mean, atol=0.0002)
    assert np.allclose(fit.error_std, std, rtol=0.04)
    expected_tau = -0.03 / np.log(rho[:2])
    assert fit.error_correlation_time[:2] == pytest.approx(tuple(expected_tau), rel=0.1)
    assert fit.error_correlation_time[2] < 0.01
    assert fit.processing == pytest.approx(0.0011)
    assert fit.latency == pytest.approx(0.0311)
    assert len(fit.sequences) == 10


def test_fit_counts_misses_within_sequences_and_ignores_frames_without_the_hand() -> None:
    here, off = (0.0, 0.0, 0.1), (0.0, -0.62, 0.9)

    def frame(sequence: str, k: int, truth: object, error: float | None) -> HandMeasurement:
        detected = None if error is None or truth is None else (truth[0] + error, *truth[1:])  # type: ignore[index]
        return HandMeasurement(sequence, 0.03 * k, truth, detected, 0.002)  # type: ignore[arg-type]

    measurements = [
        frame("a", 0, here, 0.001),
        frame("a", 1, here, None),
        frame("a", 2, here, None),  # a run of 2, ended by the sequence's end
        frame("b", 0, here, None),  # a run of 1 (not joined to a's)
        frame("b", 1, here, 0.003),
        frame("b", 2, None, None),  # no hand: not a miss
        frame("b", 3, off, None),  # out of the tracker's view: not a miss either
        frame("b", 4, here, None),
    ]
    fit = fit_hand_model(measurements)
    assert fit.frames == 6
    assert fit.detected == 2
    assert fit.miss_probability == pytest.approx(4 / 6)
    assert fit.miss_burst == pytest.approx((2 + 1 + 1) / 3)
    assert fit.error_mean == pytest.approx((0.002, 0.0, 0.0))
    assert fit.error_std == pytest.approx((0.001, 0.0, 0.0))
    assert fit.error_correlation_time == (0.0, 0.0, 0.0)  # no two detected frames in a row
    with pytest.raises(ValueError, match="frames with the hand in view"):
        fit_hand_model([frame("a", 0, None, None), frame("a", 1, off, None)])
    with pytest.raises(ValueError, match="0 of them detected"):
        fit_hand_model([frame("a", 0, here, None), frame("a", 1, here, None)])


def test_fit_round_trips_through_its_file(tmp_path: Path) -> None:
    path = tmp_path / "fit.json"
    fit = replace(SYNTHETIC, sequences=("a", "b"), command="test")
    save_hand_model(fit, path)
    assert load_hand_model(path) == fit
    data = json.loads(path.read_text())
    data["miss_probability"] = 1.5
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"fit\.json: HandModelFit\.miss_probability"):
        load_hand_model(path)
    del data["error_std"]
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"missing fields \['error_std'\]"):
        load_hand_model(path)
    with pytest.raises(ValueError, match="error_std must be three finite numbers >= 0"):
        replace(SYNTHETIC, error_std=(0.1, -0.1, 0.0))


# -- bad options -------------------------------------------------------------------------------


@pytest.mark.parametrize("source", ["tracker", "model"])
@pytest.mark.parametrize(
    ("options", "named"),
    [
        ({"rate": 0.5}, "rate"),
        ({"rate": 61}, "rate"),
        ({"rate": math.nan}, "rate"),
        ({"rate": True}, "rate"),
        ({"latency": -0.01}, "latency"),
        ({"latency": math.inf}, "latency"),
        ({"fps": 30}, "fps"),
    ],
)
def test_bad_options_name_the_option(
    bench: Workbench, source: str, options: dict[str, object], named: str
) -> None:
    with pytest.raises(ValueError, match=named):
        hand_sensor(source, bench, np.random.default_rng(0), **options)


def test_bad_source_and_option_of_the_other_sensor_are_refused(bench: Workbench) -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="source must be one of 'tracker', 'model'"):
        hand_sensor("kinect", bench, rng)
    with pytest.raises(ValueError, match="unknown option 'fit' for the tracker sensor"):
        hand_sensor(HandSource.TRACKER, bench, rng, fit=SYNTHETIC)
    with pytest.raises(ValueError, match="params must be a TrackerParams"):
        TrackerHandSensor(bench, rng, params="default")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="fit must be a HandModelFit"):
        ModelHandSensor(bench, rng, fit={"frames": 3})  # type: ignore[arg-type]


def test_polls_must_not_go_back_in_time(bench: Workbench) -> None:
    sensor = hand_sensor("model", bench, np.random.default_rng(0), rate=30)
    sensor.poll(1.0)
    with pytest.raises(ValueError, match="before the previous poll"):
        sensor.poll(0.99)
    with pytest.raises(ValueError, match="finite number of seconds"):
        sensor.poll(math.nan)
