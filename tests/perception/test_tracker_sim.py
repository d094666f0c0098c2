"""The hand tracker on the simulator's Kinect clouds, against the simulated truth."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from cobench.apps.cli.parser import main as cli_main
from cobench.apps.experiments import eval_tracker
from cobench.perception import HandTracker, TrackerParams
from cobench.perception._kernels import select_glove
from cobench.perception.table import FLAT
from cobench.scene import layout
from cobench.sim.workbench import Workbench


def scenario(name: str) -> eval_tracker.Scenario:
    return next(s for s in eval_tracker.SCENARIOS if s.name == name)


@pytest.fixture(scope="module")
def bench() -> Workbench:
    bench = Workbench(seed=0)
    yield bench  # type: ignore[misc]
    bench.close()


def glove_selection(cloud: object, params: TrackerParams) -> np.ndarray:
    c = params.colour
    out = np.empty(len(cloud.xyz), dtype=np.int64)  # type: ignore[attr-defined]
    n = select_glove(
        cloud.xyz,  # type: ignore[attr-defined]
        cloud.rgb,  # type: ignore[attr-defined]
        np.array(params.crop.bounds()),
        FLAT,
        params.table_tolerance,
        np.array([*c.hue, *c.saturation, *c.value]),
        out,
    )
    return out[:n]


def test_default_colour_range_takes_the_rendered_glove_and_nothing_else(bench: Workbench) -> None:
    """The default HSV range, measured on the render: nearly every glove point of the
    cloud passes, and no point away from the glove does (table, blocks, arms, forearm).

    The only others that pass are a few anti-aliased pixels on the glove's silhouette, whose
    colour is part glove and whose depth is the table's (clustering drops them)."""
    params = TrackerParams()
    bench.reset(0)
    for arm in layout.ARM_NAMES:  # the arms out over the table, near the blocks
        bench.arm(arm).reset(np.asarray(eval_tracker.ARM_OVER_TABLE))
    for hand in [(0.0, -0.25, 0.1), (0.55, 0.15, 0.05), (-0.45, 0.1, 0.3), (0.15, -0.08, 0.03)]:
        bench.set_hand(hand)
        bench.step(0.01)
        cloud = bench.camera().capture()
        truth = bench.hand_position()
        seen = eval_tracker.glove_points_seen(cloud, truth)
        chosen = glove_selection(cloud, params)
        points = cloud.xyz[chosen].astype(np.float64)
        away = np.linalg.norm(points - truth, axis=1) > 0.06
        silhouette = away & (points[:, 2] < 0.02)
        assert np.array_equal(away, silhouette), points[away & ~silhouette]
        assert np.count_nonzero(silhouette) <= 0.02 * chosen.size
        assert chosen.size >= 0.9 * seen, (chosen.size, seen)


def test_no_detection_without_the_hand_while_the_arms_sweep_over_the_blocks(
    bench: Workbench,
) -> None:
    records = eval_tracker.run_scenario(scenario("no hand"), seed=0, bench=bench)
    assert len(records) > 60
    assert all(r.truth is None for r in records)
    assert [r.t for r in records if r.detected is not None] == []


def test_hand_under_an_arm_is_tracked(bench: Workbench) -> None:
    records = eval_tracker.run_scenario(scenario("under the arm"), seed=0, bench=bench)
    f = eval_tracker.figures(records)
    assert f.visible_frames > 90
    assert f.detection_rate >= 0.95
    assert f.median <= 0.015
    assert f.p95 <= 0.04
    # The arm really hid part of the glove: some frames saw less than half of it.
    full = max(r.visible_points for r in records)
    assert min(r.visible_points for r in records) < 0.5 * full


def test_eval_command_prints_the_figures(capsys: pytest.CaptureFixture[str], monkeypatch) -> None:  # type: ignore[no-untyped-def]
    short = (
        replace(scenario("pointing"), duration=0.6),
        replace(scenario("no hand"), duration=0.3),
    )
    monkeypatch.setattr(eval_tracker, "SCENARIOS", short)
    assert cli_main(["eval", "tracker", "--seed", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["seed"] == 1
    assert report["meets_targets"] is True
    overall = report["overall"]
    assert overall["frames"] == 30
    assert overall["false_detections"] == 0
    assert overall["detection_rate"] == 1.0
    assert report["scenarios"]["no hand"]["median"] is None  # nothing to measure: null
    assert cli_main(["eval", "tracker"]) == 0
    text = capsys.readouterr().out
    assert "median" in text
    assert "met" in text


def test_tracker_is_deterministic_on_the_same_seed() -> None:
    short = replace(scenario("pointing"), duration=0.3)
    a = eval_tracker.run_scenario(short, seed=2)
    b = eval_tracker.run_scenario(short, seed=2)
    assert [r.detected for r in a] == [r.detected for r in b]


@pytest.mark.slow
def test_all_scenarios_meet_the_targets() -> None:
    report, records = eval_tracker.evaluate(seed=0)
    o = report.overall
    assert o.frames == len(records) > 500
    assert o.median <= 0.015, eval_tracker.format_report(report)
    assert o.p95 <= 0.04, eval_tracker.format_report(report)
    assert o.detection_rate >= 0.95, eval_tracker.format_report(report)
    assert o.false_detections == 0
    assert o.no_hand_frames > 60
    for name, f in report.scenarios.items():
        if f.visible_frames:
            assert f.detection_rate >= 0.95, name
            assert f.p95 <= 0.04, name
    assert o.meets_targets()
    assert HandTracker().params == TrackerParams()
