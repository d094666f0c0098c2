"""The hand tracker on synthetic clouds (the fake camera): every branch, no simulator."""

from __future__ import annotations

import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from cobench.perception import (
    CropBox,
    FakeCloudSource,
    HandTracker,
    HsvRange,
    PointCloud,
    Scene,
    TrackerParams,
    synthetic_cloud,
)
from cobench.perception.fake import BLOCKS
from cobench.perception.params import TABLE_SIZE

SURFACE = 0.012  # the default surface_offset: the seen top's centroid is this far above


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def cloud_with(gloves: tuple[tuple[float, float, float], ...], t: float = 0.0, **kw: object):
    return synthetic_cloud(Scene(gloves=gloves, **kw), t, rng())  # type: ignore[arg-type]


def test_finds_a_single_glove_at_its_centre() -> None:
    detection = HandTracker().update(cloud_with(((0.2, -0.1, 0.15),)))
    assert detection is not None
    # The fake glove's top face: its visible centroid sits 2/3 of the half height above.
    assert np.allclose(detection.position[:2], (0.2, -0.1), atol=0.003)
    assert detection.position[2] == pytest.approx(0.15, abs=0.004)
    assert detection.confidence == pytest.approx(1.0)
    assert not detection.ambiguous
    assert detection.clusters == 1
    assert detection.t == 0.0


def test_no_glove_gives_none_and_the_blocks_are_never_the_glove() -> None:
    tracker = HandTracker()
    for k in range(5):
        assert tracker.update(synthetic_cloud(Scene(gloves=()), k / 30, rng(k))) is None
    assert tracker.last is not None
    assert tracker.last.glove_points == 0  # red, green, blue and the table: none passes


def test_the_table_plane_and_the_crop_are_removed() -> None:
    tracker = HandTracker()
    # Yellow points on the table (a sticker) and above the crop: neither is a hand.
    sticker = np.column_stack([np.linspace(-0.05, 0.05, 400), np.zeros(400), np.full(400, 0.003)])
    high = sticker + np.array([0.3, 0.0, 0.7])
    outside = sticker + np.array([0.0, -0.6, 0.1])  # off the table's near edge
    yellow = (240, 215, 25)
    scene = Scene(gloves=(), extra=((sticker, yellow), (high, yellow), (outside, yellow)))
    assert tracker.update(synthetic_cloud(scene, 0.0, rng())) is None
    assert tracker.last is not None
    assert tracker.last.glove_points == 0


def test_partly_hidden_glove_is_still_tracked() -> None:
    tracker = HandTracker()
    centre = (0.1, -0.1, 0.08)
    assert tracker.update(cloud_with((centre,), 0.0)) is not None
    # An arm link 4 cm wide across the glove's middle, 20 cm up.
    arm = ((0.1, -0.1, 0.25, 0.02, 0.2),)
    detection = tracker.update(cloud_with((centre,), 1 / 30, occluders=arm))
    assert detection is not None
    assert not detection.ambiguous  # the two halves are one glove
    assert detection.confidence < 1.0
    assert np.linalg.norm(detection.position[:2] - centre[:2]) < 0.01


def test_a_glove_cut_by_an_occluder_is_centred_from_its_seen_edge() -> None:
    tracker = HandTracker()
    centre = (0.1, -0.1, 0.08)
    for k in range(3):  # seen whole: the tracker learns its width
        assert tracker.update(cloud_with((centre,), k / 30)) is not None
    # An arm hides the glove's right part (x > 0.075): only a 3.5 cm strip stays in view.
    arm = ((0.13, -0.1, 0.25, 0.055, 0.2),)
    detection = tracker.update(cloud_with((centre,), 3 / 30, occluders=arm))
    assert detection is not None
    assert detection.points < 0.5 * 250
    seen = tracker.last
    assert seen is not None
    assert seen.clusters[0].centroid[0] < 0.08  # the seen part's centroid is 2.5 cm off ...
    assert detection.measured[0] == pytest.approx(0.1, abs=0.004)  # ... the estimate is not


def test_several_gloves_keep_the_track_and_flag_ambiguity() -> None:
    path = [(-0.3 + 0.01 * k, -0.1, 0.1) for k in range(10)]
    source = FakeCloudSource(path, rng(), distractors=((0.4, 0.1, 0.2),))
    tracker = HandTracker()
    first = None
    for k, (cloud, truth) in enumerate(source):
        detection = tracker.update(cloud)
        assert detection is not None
        assert truth is not None
        if k == 0:
            first = detection
        assert detection.ambiguous
        assert detection.clusters == 2
        assert detection.confidence <= 0.5
        assert np.linalg.norm(detection.position[:2] - truth[:2]) < 0.01
    assert first is not None


def test_the_track_is_kept_over_a_bigger_blob_and_lost_after_a_while() -> None:
    params = TrackerParams()
    tracker = HandTracker(params)
    hand = (-0.3, -0.1, 0.3)
    assert tracker.update(cloud_with((hand,), 0.0)) is not None
    # The hand vanishes; another glove appears far away: not taken while the track lives.
    far = (0.5, 0.2, 0.05)
    assert tracker.update(cloud_with((far,), 0.1)) is None
    assert tracker.tracking
    # After lost_after seconds, the other glove is taken as the hand.
    later = 0.1 + params.lost_after + 0.05
    detection = tracker.update(cloud_with((far,), later))
    assert detection is not None
    assert np.allclose(detection.position[:2], far[:2], atol=0.005)


def test_the_largest_blob_is_taken_without_a_track() -> None:
    big, small = (0.3, 0.0, 0.1), (-0.3, 0.0, 0.1)
    extra_small = np.column_stack(
        [np.full(60, small[0]) + np.linspace(0, 0.02, 60), np.full(60, small[1]), np.full(60, 0.1)]
    )
    scene = Scene(gloves=(big,), extra=((extra_small, (240, 215, 25)),))
    detection = HandTracker().update(synthetic_cloud(scene, 0.0, rng()))
    assert detection is not None
    assert np.allclose(detection.position[:2], big[:2], atol=0.005)
    assert detection.ambiguous


def test_kalman_smoothing_follows_a_moving_hand_with_explicit_time() -> None:
    path = [(-0.3 + 0.5 * k / 30, -0.1, 0.1) for k in range(30)]  # 0.5 m/s along x
    tracker = HandTracker()
    errors = []
    for cloud, truth in FakeCloudSource(path, rng(), rate=30.0):
        detection = tracker.update(cloud)
        assert detection is not None
        assert truth is not None
        errors.append(np.linalg.norm(detection.position[:2] - truth[:2]))
    assert max(errors) < 0.01
    assert detection.velocity[0] == pytest.approx(0.5, abs=0.1)


def test_same_input_gives_the_same_output_bit_for_bit() -> None:
    def run() -> list[np.ndarray]:
        path = [(0.01 * k, -0.1, 0.1 + 0.005 * k) for k in range(8)]
        tracker = HandTracker()
        out = []
        for cloud, _ in FakeCloudSource(path, rng(3)):
            detection = tracker.update(cloud)
            assert detection is not None
            out.append(detection.position)
        return out

    assert all(np.array_equal(a, b) for a, b in zip(run(), run(), strict=True))


def test_bad_clouds_raise_and_leave_the_track_alone() -> None:
    tracker = HandTracker()
    good = cloud_with(((0.0, -0.1, 0.1),), 1.0)
    before = tracker.update(good)
    assert before is not None
    with pytest.raises(ValueError, match="older"):
        tracker.update(cloud_with(((0.2, -0.1, 0.1),), 0.5))
    flat = SimpleNamespace(xyz=np.zeros((5, 2)), rgb=np.zeros((5, 3), dtype=np.uint8), t=2.0)
    with pytest.raises(ValueError, match="shape"):
        tracker.update(flat)
    after = tracker.update(cloud_with(((0.0, -0.1, 0.1),), 1.0))  # equal time is fine
    assert after is not None
    assert np.allclose(after.position, before.position, atol=1e-3)


def test_point_cloud_checks_its_arrays() -> None:
    xyz = np.zeros((4, 3), dtype=np.float32)
    with pytest.raises(ValueError, match="shape of xyz"):
        PointCloud(xyz, np.zeros((3, 3), dtype=np.uint8), 0.0)
    with pytest.raises(ValueError, match="uint8"):
        PointCloud(xyz, np.zeros((4, 3), dtype=np.int32), 0.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="finite"):
        PointCloud(xyz, np.zeros((4, 3), dtype=np.uint8), float("nan"))


def test_nan_points_are_ignored() -> None:
    cloud = cloud_with(((0.0, -0.1, 0.1),))
    xyz = cloud.xyz.copy()
    xyz[::3] = np.nan
    detection = HandTracker().update(PointCloud(xyz, cloud.rgb, 0.0))
    assert detection is not None
    assert np.all(np.isfinite(detection.position))


def test_fitted_table_plane_handles_a_tilted_table() -> None:
    # A camera 1 cm off and tilted 0.5 degree: the fixed plane would keep a strip of table.
    tilt = (0.0087, 0.0, 0.01)
    scene = Scene(gloves=((0.0, -0.1, 0.12),), table_tilt=tilt, spacing=0.004)
    tracker = HandTracker(TrackerParams(table="fit"))
    detection = tracker.update(synthetic_cloud(scene, 0.0, rng()))
    assert np.allclose(tracker.table_plane, tilt, atol=2e-3)
    assert detection is not None


def test_hsv_range_can_wrap_through_red() -> None:
    red_glove = HsvRange(hue=(340.0, 20.0), saturation=(0.5, 1.0))
    tracker = HandTracker(TrackerParams(colour=red_glove))
    detection = tracker.update(synthetic_cloud(Scene(gloves=()), 0.0, rng()))
    assert detection is not None  # the red block is the only red thing
    red = BLOCKS[0]
    assert np.allclose(detection.position[:2], red.center, atol=0.01)


def test_crop_box_is_the_table_footprint_by_default() -> None:
    from cobench.scene import layout

    assert layout.TABLE_SIZE == TABLE_SIZE
    crop = CropBox()
    assert crop.x == (-TABLE_SIZE[0] / 2, TABLE_SIZE[0] / 2)
    assert crop.y == (-TABLE_SIZE[1] / 2, TABLE_SIZE[1] / 2)
    assert crop.z == (0.005, 0.6)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: CropBox(z=(0.6, 0.1)), "CropBox.z"),
        (lambda: HsvRange(hue=(10.0, 10.0)), "HsvRange.hue"),
        (lambda: HsvRange(saturation=(0.5, 1.5)), "HsvRange.saturation"),
        (lambda: TrackerParams(voxel=0.0), "TrackerParams.voxel"),
        (lambda: TrackerParams(min_points=0), "TrackerParams.min_points"),
        (lambda: TrackerParams(width_rate=1.5), "TrackerParams.width_rate"),
        (lambda: TrackerParams(truncation=-0.01), "TrackerParams.truncation"),
        (lambda: TrackerParams(table="ransac"), "TrackerParams.table"),  # type: ignore[arg-type]
        (lambda: TrackerParams(viewpoint=(0.0, 1.0)), "TrackerParams.viewpoint"),  # type: ignore[arg-type]
    ],
)
def test_params_are_checked(make: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        make()  # type: ignore[operator]


def test_perception_loads_neither_the_simulator_nor_the_network() -> None:
    code = (
        "import sys, numpy as np; import cobench.perception as p;"
        "from cobench.perception import mcap_source;"
        "from cobench.perception.fake import Scene, synthetic_cloud;"
        "p.HandTracker().update(synthetic_cloud(Scene(), 0.0, np.random.default_rng(0)));"
        "bad = [m for m in sys.modules if m in ('mujoco', 'mink', 'zenoh')"
        " or m.startswith(('cobench.sim', 'cobench.runtime', 'cobench.apps.web'))];"
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
