"""``cobench eval tracker``: the hand tracker against the simulator's truth.

Scripted human motions are played on the simulated workbench and filmed by its Kinect at
about 30 frames a second: reaches over the whole table, pointing at the blocks, pushing the
blue base, passes under an arm held out over the table and an arm sweeping over a still hand,
and a stretch with the hand away from the table while both arms move over the blocks. Each
frame's detection is compared with the glove's true centre (``Workbench.hand_position``).

A frame counts as "glove visible" when at least ``VISIBLE_POINTS`` points of the cloud lie on
the true glove (within 1 cm of its ellipsoid) and are yellowish by a looser colour test than
the tracker's own; the detection rate is over those frames. A detection in a frame of the
"no hand" stretch is a false detection.

With ``--fit PATH`` the frames of several seeds are also fitted into the model of the tracker
that scenario episodes use as their fast hand sensor (``cobench.scenarios.hand_sensing``:
error per axis, its correlation time, misses and their runs, processing time), written as
JSON; the shipped fit is made by ``cobench eval tracker --seeds 0 1 2 --fit
src/cobench/data/hand_model.json`` (docs/hand-sensing.md).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from cobench.scenarios.hand_model import (
    HandMeasurement,
    HandModelFit,
    fit_hand_model,
    save_hand_model,
)
from cobench.scene import layout

if TYPE_CHECKING:  # the tracker (numba) and the simulator (MuJoCo) load when a run starts
    from cobench.perception import TrackerParams
    from cobench.sim.camera import PointCloud
    from cobench.sim.workbench import Workbench

FloatArray = NDArray[np.float64]

GLOVE_HALF = (layout.HAND_RADIUS, layout.HAND_RADIUS * 0.8, layout.HAND_RADIUS * 0.45)
"""The simulated glove's semi-axes (m): an ellipsoid centred on ``Workbench.hand_position``."""

FRAME_PERIOD = 0.03
"""Seconds between frames (33 fps, about the Kinect's 30)."""

SUBSTEP = 0.01
"""The human's script is updated this often between frames."""

VISIBLE_POINTS = 40
"""Glove points a frame needs for the glove to count as visible (a full view has ~500)."""

ARM_OVER_TABLE = (2.9496, 1.7, -1.5, 1.7, 2.92)
"""An arm held out over the table towards the human, its links about 0.25 m up, reaching
to y = -0.28 (facing the human, joint 1 at mid-range)."""

AWAY = ((0.0, -0.62, 0.9), (0.3, -0.6, 0.35))
"""Where the hand is in the "no hand" stretch: off the table's near edge, outside the crop
(first also above the camera's view, then low, beside the table, within its view)."""

TARGETS = {"median": 0.015, "p95": 0.04, "detection_rate": 0.95, "false_detections": 0}
"""The issue's acceptance figures: planar error median and 95th percentile (m), detection rate
while visible, false detections."""


def sim_params() -> TrackerParams:
    """The tracker's defaults, told where the simulated Kinect is (for the line of sight)."""
    from cobench.perception import TrackerParams

    return TrackerParams(viewpoint=layout.KINECT_POSITION)


@dataclass(frozen=True, slots=True)
class ArmMove:
    """At ``at`` s into the scenario, move ``arm`` to ``q`` in ``duration`` s."""

    at: float
    arm: str
    q: tuple[float, ...]
    duration: float


@dataclass(frozen=True, slots=True)
class Scenario:
    """One scripted stretch: the human's script (or the hand held ``away``) and arm moves."""

    name: str
    script: dict[str, Any] | None
    duration: float
    start_hand: tuple[float, float, float] = layout.HAND_START
    arms_start: tuple[tuple[str, tuple[float, ...]], ...] = ()
    arm_moves: tuple[ArmMove, ...] = ()
    away: tuple[tuple[float, float, float], ...] = ()


def _swung(yaw: float) -> tuple[float, ...]:
    """``ARM_OVER_TABLE`` turned by ``yaw`` rad about joint 1 (sweeping it across the table)."""
    return (ARM_OVER_TABLE[0] + yaw, *ARM_OVER_TABLE[1:])


def _reach(target: Sequence[float], duration: float, label: str = "") -> dict[str, Any]:
    return {"action": "reach", "target": list(target), "duration": duration, "label": label}


SCENARIOS: tuple[Scenario, ...] = (
    Scenario(
        "reaches",
        {
            "actions": [
                _reach((0.45, -0.1, 0.15), 1.0),
                _reach((0.62, 0.2, 0.06), 0.9),
                _reach((-0.5, 0.12, 0.22), 1.3),
                _reach((-0.2, -0.28, 0.4), 0.8),
                _reach(layout.HAND_START, 0.6),
            ]
        },
        4.8,
    ),
    Scenario(
        "pointing",
        {
            "actions": [
                {"action": "point", "target": [-0.38, 0.04], "duration": 0.9},
                {"action": "pause", "duration": 0.3},
                {"action": "point", "target": [0.15, 0.0], "duration": 0.8},
                {"action": "point", "target": [-0.1, 0.02], "duration": 0.6},
            ]
        },
        2.7,
    ),
    Scenario(
        "pushing",
        {
            "actions": [
                {
                    "action": "push",
                    "block": "blue_block",
                    "to": list(layout.JOIN_SITE),
                    "duration": 3.0,
                },
            ]
        },
        3.1,
    ),
    Scenario(
        "under the arm",
        {
            "actions": [
                _reach((-0.5, -0.05, 0.06), 0.5),
                _reach((0.0, -0.05, 0.06), 1.4, "under"),
                _reach((-0.25, -0.12, 0.1), 0.6, "under"),
                _reach((-0.25, 0.0, 0.05), 0.6, "under"),
            ]
        },
        3.2,
        start_hand=(-0.5, -0.2, 0.12),
        arms_start=(("left_arm", ARM_OVER_TABLE),),
    ),
    Scenario(
        "arm sweeps over the hand",
        {"actions": [{"action": "pause", "duration": 2.7}]},
        2.7,
        start_hand=(0.25, -0.07, 0.06),
        arms_start=(("right_arm", ARM_OVER_TABLE),),
        arm_moves=(ArmMove(0.1, "right_arm", layout.REST_POSE, 2.0),),
    ),
    Scenario(
        "no hand",
        None,
        2.4,
        arms_start=(("left_arm", _swung(0.5)), ("right_arm", _swung(-0.5))),
        arm_moves=(
            ArmMove(0.0, "left_arm", _swung(-0.35), 2.0),
            ArmMove(0.0, "right_arm", _swung(0.35), 2.0),
        ),
        away=AWAY,
    ),
)
"""The stretches of the evaluation, about 19 s of simulated time (about 640 frames)."""


@dataclass(frozen=True, slots=True)
class FrameRecord:
    """One frame: the truth, whether the glove was visible, and what the tracker said."""

    scenario: str
    t: float
    truth: tuple[float, float, float] | None
    visible_points: int
    detected: tuple[float, float, float] | None
    confidence: float
    ambiguous: bool
    seconds: float

    @property
    def visible(self) -> bool:
        """Whether the glove was in view (see ``VISIBLE_POINTS``)."""
        return self.truth is not None and self.visible_points >= VISIBLE_POINTS

    def measurement(self, sequence: str) -> HandMeasurement:
        """This frame as one of ``sequence``'s measurements for the hand model's fit."""
        return HandMeasurement(sequence, self.t, self.truth, self.detected, self.seconds)

    @property
    def planar_error(self) -> float | None:
        """Detection to truth in the table plane (m), when both exist."""
        if self.truth is None or self.detected is None:
            return None
        return math.hypot(self.detected[0] - self.truth[0], self.detected[1] - self.truth[1])


@dataclass(frozen=True, slots=True)
class Figures:
    """Summary of a set of frames (errors in m)."""

    frames: int
    visible_frames: int
    detected_visible: int
    detection_rate: float
    median: float
    p95: float
    max_error: float
    z_median: float
    false_detections: int
    no_hand_frames: int
    tracker_ms_median: float

    def meets_targets(self) -> bool:
        """Whether the figures meet the issue's targets (``TARGETS``)."""
        return (
            self.median <= TARGETS["median"]
            and self.p95 <= TARGETS["p95"]
            and self.detection_rate >= TARGETS["detection_rate"]
            and self.false_detections <= TARGETS["false_detections"]
        )


@dataclass(frozen=True, slots=True)
class Report:
    """Figures for all frames and per scenario."""

    seed: int
    overall: Figures
    scenarios: dict[str, Figures] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (``--json``); a figure with no frames to measure is null."""
        return {
            "seed": self.seed,
            "targets": TARGETS,
            "meets_targets": self.overall.meets_targets(),
            "overall": _nulls(asdict(self.overall)),
            "scenarios": {name: _nulls(asdict(f)) for name, f in self.scenarios.items()},
        }


def _nulls(figures: dict[str, Any]) -> dict[str, Any]:
    return {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in figures.items()}


def glove_points_seen(cloud: PointCloud, centre: FloatArray) -> int:
    """Points of ``cloud`` on the glove centred at ``centre``: within 1 cm of its ellipsoid
    and yellowish (hue 30° to 80°, saturation over 0.3): the truth for visibility."""
    margin = 0.01
    half = np.asarray(GLOVE_HALF) + margin
    offset = cloud.xyz.astype(np.float64) - centre
    near = np.einsum("ij,ij->i", offset / half, offset / half) <= 1.0
    if not near.any():
        return 0
    rgb = cloud.rgb[near].astype(np.float64)
    top, low = rgb.max(axis=1), rgb.min(axis=1)
    delta = top - low
    saturation = np.where(top > 0, delta / np.maximum(top, 1.0), 0.0)
    r, g, b = rgb.T
    safe = np.maximum(delta, 1e-9)
    hue = np.where(
        top == r,
        (60.0 * (g - b) / safe) % 360.0,
        np.where(top == g, 60.0 * ((b - r) / safe + 2), 60.0 * ((r - g) / safe + 4)),
    )
    return int(np.count_nonzero((saturation > 0.3) & (hue >= 30.0) & (hue <= 80.0)))


def frames(bench: Workbench, scenario: Scenario, seed: int) -> Iterator[tuple[PointCloud, bool]]:
    """Play ``scenario`` from a reset workbench; yield each frame's cloud and whether the
    hand is in the scene (False in the "no hand" stretch)."""
    from cobench.sim.human import HumanScript, SimulatedHuman

    bench.reset(seed)
    if scenario.away:
        bench.set_hand(scenario.away[0])
    else:
        bench.set_hand(scenario.start_hand)
    for name, q in scenario.arms_start:
        bench.arm(name).reset(np.asarray(q, dtype=np.float64))
    bench.step(SUBSTEP)
    human = None
    if scenario.script is not None:
        human = SimulatedHuman(
            bench, HumanScript.from_dict(scenario.script), np.random.default_rng(seed)
        )
    pending = sorted(scenario.arm_moves, key=lambda m: m.at)
    camera = bench.camera()
    start = bench.time
    substeps = round(FRAME_PERIOD / SUBSTEP)
    count = round(scenario.duration / FRAME_PERIOD)
    for k in range(count):
        for _ in range(substeps):
            elapsed = bench.time - start
            while pending and pending[0].at <= elapsed + 1e-9:
                move = pending.pop(0)
                bench.arm(move.arm).command_joints(np.asarray(move.q), move.duration)
            if scenario.away:
                bench.set_hand(scenario.away[min(len(scenario.away) - 1, 2 * k // count)])
            # The hand first, then the step: the renderer draws the bodies as of the last
            # step, so this way the frame shows the hand where ``hand_position`` says it is.
            if human is not None:
                human.update()
            bench.step(SUBSTEP)
        yield camera.capture(), not scenario.away


def run_scenario(
    scenario: Scenario,
    seed: int = 0,
    params: TrackerParams | None = None,
    bench: Workbench | None = None,
) -> list[FrameRecord]:
    """Play one scenario and track every frame with a fresh tracker (``params`` default:
    ``sim_params()``)."""
    from cobench.perception import HandTracker
    from cobench.sim.workbench import Workbench

    own = bench is None
    bench = Workbench(seed=seed) if bench is None else bench
    tracker = HandTracker(sim_params() if params is None else params)
    records = []
    try:
        for cloud, present in frames(bench, scenario, seed):
            truth = bench.hand_position()
            started = time.perf_counter()
            detection = tracker.update(cloud)
            seconds = time.perf_counter() - started
            records.append(
                FrameRecord(
                    scenario=scenario.name,
                    t=cloud.t,
                    truth=_triple(truth) if present else None,
                    visible_points=glove_points_seen(cloud, truth) if present else 0,
                    detected=None if detection is None else _triple(detection.position),
                    confidence=0.0 if detection is None else detection.confidence,
                    ambiguous=False if detection is None else detection.ambiguous,
                    seconds=seconds,
                )
            )
    finally:
        if own:
            bench.close()
    return records


def _triple(v: FloatArray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def figures(records: Sequence[FrameRecord]) -> Figures:
    """The summary figures of ``records``."""
    visible = [r for r in records if r.visible]
    detected = [r for r in visible if r.detected is not None]
    errors = np.array([r.planar_error for r in detected], dtype=np.float64)
    z_errors = np.array(
        [abs(r.detected[2] - r.truth[2]) for r in detected if r.detected and r.truth]
    )
    absent = [r for r in records if r.truth is None]

    def stat(values: NDArray[np.float64], q: float) -> float:
        return float(np.percentile(values, q)) if values.size else math.nan

    return Figures(
        frames=len(records),
        visible_frames=len(visible),
        detected_visible=len(detected),
        detection_rate=len(detected) / len(visible) if visible else math.nan,
        median=stat(errors, 50),
        p95=stat(errors, 95),
        max_error=float(errors.max()) if errors.size else math.nan,
        z_median=stat(z_errors, 50),
        false_detections=sum(r.detected is not None for r in absent),
        no_hand_frames=len(absent),
        tracker_ms_median=1e3 * float(np.median([r.seconds for r in records]))
        if records
        else math.nan,
    )


def evaluate(
    seed: int = 0,
    scenarios: Sequence[Scenario] = SCENARIOS,
    params: TrackerParams | None = None,
) -> tuple[Report, list[FrameRecord]]:
    """Run ``scenarios`` on one workbench; the report and every frame."""
    from cobench.sim.workbench import Workbench

    bench = Workbench(seed=seed)
    records: list[FrameRecord] = []
    per: dict[str, Figures] = {}
    try:
        for scenario in scenarios:
            part = run_scenario(scenario, seed, params, bench)
            per[scenario.name] = figures(part)
            records.extend(part)
    finally:
        bench.close()
    return Report(seed, figures(records), per), records


FIT_SEEDS = (0, 1, 2)
"""The seeds whose frames the shipped hand model is fitted to."""


def fit_model(
    seeds: Sequence[int] = FIT_SEEDS,
    scenarios: Sequence[Scenario] = SCENARIOS,
    params: TrackerParams | None = None,
) -> tuple[HandModelFit, list[Report]]:
    """Evaluate ``scenarios`` once per seed and fit the hand model to all their frames (each
    seed's scenario one sequence, ``"seed N: name"``); the fit and each seed's report."""
    if not seeds:
        raise ValueError("fit_model needs at least one seed")
    measurements: list[HandMeasurement] = []
    reports = []
    for seed in seeds:
        report, records = evaluate(seed, scenarios, params)
        reports.append(report)
        measurements.extend(r.measurement(f"seed {seed}: {r.scenario}") for r in records)
    return fit_hand_model(measurements), reports


def format_fit(fit: HandModelFit) -> str:
    """The fit as a few lines of text."""

    def mm(values: Sequence[float], sign: str = "") -> str:
        return ", ".join(f"{v * 1e3:{sign}.2f}" for v in values)

    return "\n".join(
        [
            f"hand model: {fit.frames} frames with the hand in view ({fit.detected} detected) "
            f"at {fit.frame_period * 1e3:.0f} ms, {len(fit.sequences)} sequences",
            f"error mean (x, y, z) {mm(fit.error_mean, '+')} mm, std {mm(fit.error_std)} mm",
            "error correlation time (x, y, z) "
            + ", ".join(f"{v * 1e3:.0f}" for v in fit.error_correlation_time)
            + " ms",
            f"misses {100 * fit.miss_probability:.2f}% in runs of {fit.miss_burst:.2f} frames; "
            f"processing {fit.processing * 1e3:.2f} ms, latency {fit.latency * 1e3:.1f} ms",
        ]
    )


def _cm(value: float) -> str:
    return "-" if math.isnan(value) else f"{value * 100:.2f} cm"


def format_report(report: Report) -> str:
    """The report as a text table."""
    lines = [
        f"hand tracker vs simulated truth (seed {report.seed}, {FRAME_PERIOD * 1e3:.0f} ms frames)",
        f"{'scenario':<26}{'frames':>7}{'visible':>8}{'detected':>9}{'median':>10}{'p95':>10}"
        f"{'max':>10}{'false':>6}",
    ]
    rows = [*report.scenarios.items(), ("all", report.overall)]
    for name, f in rows:
        rate = "-" if math.isnan(f.detection_rate) else f"{100 * f.detection_rate:.1f}%"
        lines.append(
            f"{name:<26}{f.frames:>7}{f.visible_frames:>8}{rate:>9}{_cm(f.median):>10}"
            f"{_cm(f.p95):>10}{_cm(f.max_error):>10}{f.false_detections:>6}"
        )
    o = report.overall
    lines.append(
        f"targets: median <= {_cm(TARGETS['median'])}, p95 <= {_cm(TARGETS['p95'])}, "
        f"detection >= {100 * TARGETS['detection_rate']:.0f}%, false detections 0 "
        f"({o.no_hand_frames} frames without the hand): "
        + ("met" if o.meets_targets() else "MISSED")
    )
    lines.append(
        f"height error median {_cm(o.z_median)}; tracker {o.tracker_ms_median:.2f} ms a frame "
        "(median)"
    )
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    """Run the evaluation (with ``--fit``, for each of ``--seeds`` and write the hand model);
    exit 0 when the targets are met, 1 otherwise."""
    if args.fit is not None:
        return _fit_main(args)
    report, _ = evaluate(seed=args.seed, scenarios=SCENARIOS)
    if args.json:
        json.dump(report.to_dict(), sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(format_report(report))
    return 0 if report.overall.meets_targets() else 1


def _fit_main(args: argparse.Namespace) -> int:
    folder = args.fit.resolve().parent
    if not folder.is_dir():
        print(f"cobench eval tracker: --fit {args.fit}: no folder {folder}", file=sys.stderr)
        return 2
    seeds = tuple(args.seeds)
    fit, reports = fit_model(seeds, SCENARIOS)
    command = f"cobench eval tracker --seeds {' '.join(map(str, seeds))} --fit {args.fit}"
    fit = replace(fit, command=command)
    save_hand_model(fit, args.fit)
    if args.json:
        out = {"reports": [r.to_dict() for r in reports], "fit": fit.to_dict()}
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        for report in reports:
            print(format_report(report), end="\n\n")
        print(format_fit(fit))
        print(f"written to {args.fit}")
    return 0 if all(r.overall.meets_targets() for r in reports) else 1


def add_command(evaluations: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``tracker`` under ``cobench eval``."""
    tracker = evaluations.add_parser(
        "tracker",
        help="the RGB-D hand tracker against the simulator's truth",
        description="Plays scripted hand motions (reaches, pointing, a push, passes under and "
        "beside the arms, no hand) on the simulated workbench, tracks the glove in every "
        "Kinect frame and prints the planar error (median, 95th percentile), the detection "
        "rate while the glove is visible and the false detections. Exit 1 if a target is "
        "missed.",
    )
    tracker.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    tracker.add_argument("--json", action="store_true", help="print the figures as JSON")
    tracker.add_argument(
        "--fit",
        type=Path,
        metavar="PATH",
        help="also fit the model of the tracker that episodes can sense the hand with "
        "(error, misses, latency) to the frames of every seed in --seeds, and write it to "
        "PATH as JSON (--seed is then not used)",
    )
    tracker.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=list(FIT_SEEDS),
        metavar="N",
        help="the seeds of --fit (default: " + " ".join(map(str, FIT_SEEDS)) + ")",
    )
    tracker.set_defaults(handler=main)
