"""The Kinect source without a Kinect: the simulated Kinect's frames written as a fakenect
dump and played through libfreenect's own playback library (Debian's libfreenect0.5 ships
it), behind the same libfreenect calls the live source makes. fakenect plays raw 11-bit
depth, so the clouds match the simulator's within the raw disparity's steps (about 9 mm at
the table, 1.7 m away). The registered millimetre depth of a live Kinect cannot be played
by this fakenect; its conversion is the one the RealSense test checks."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

from cobench.perception import HandTracker, TrackerParams
from cobench.perception.kinect import (
    KinectSource,
    metres_to_raw,
    raw_to_metres,
    read_fakenect_index,
    write_fakenect_dump,
)

if TYPE_CHECKING:
    from conftest import SimFrame  # the sim_frames fixture's frames

T0 = 500.0
PERIOD = 0.05
RAW_STEP = 0.0030711016
"""d(depth)/d(raw) = RAW_STEP * depth² (m): the raw disparity's step at a depth."""


@pytest.fixture(scope="module")
def dump(sim_frames: list[SimFrame], tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("fakenect")
    frames = [(T0 + n * PERIOD, f.depth, f.rgb) for n, f in enumerate(sim_frames)]
    assert write_fakenect_dump(directory, frames) == len(sim_frames)
    return directory


def play(dump: Path, camera_to_world: np.ndarray | None, frame: SimFrame) -> list:
    source = KinectSource(camera_to_world, dump=dump, intrinsics=frame.intrinsics)
    try:
        clouds = []
        while (cloud := source()) is not None:
            clouds.append(cloud)
        assert source() is None
        return clouds
    finally:
        source.close()


def test_a_dump_plays_through_libfreenect_as_the_simulators_clouds(
    dump: Path, sim_frames: list[SimFrame]
) -> None:
    clouds = play(dump, sim_frames[0].camera_to_world, sim_frames[0])
    assert [c.t for c in clouds] == pytest.approx([T0 + n * PERIOD for n in range(3)])
    for cloud, frame in zip(clouds, sim_frames, strict=True):
        assert cloud.frame == "kinect"
        assert len(cloud) == len(frame.cloud)
        ours, theirs = frame.camera_frame(cloud.xyz), frame.camera_frame(frame.cloud.xyz)
        half_step = 0.5 * RAW_STEP * theirs[:, 2] ** 2 * 1.01 + 1e-5
        assert np.all(np.abs(ours[:, 2] - theirs[:, 2]) <= half_step)
        np.testing.assert_allclose(
            ours[:, :2] / ours[:, 2:], theirs[:, :2] / theirs[:, 2:], atol=1e-5
        )
        assert np.array_equal(cloud.rgb, frame.cloud.rgb)  # each RGB frame with its depth
        viewpoint = tuple(float(v) for v in frame.camera_to_world[:3, 3])
        found = HandTracker(TrackerParams(viewpoint=viewpoint)).update(cloud)  # type: ignore[arg-type]
        assert found is not None
        assert np.linalg.norm(found.position - frame.hand) < 0.02


def test_every_source_plays_the_dump_from_its_start(dump: Path, sim_frames: list[SimFrame]) -> None:
    """fakenect keeps its place in globals: a second source (a looped recording) has a copy
    of its own and starts again; without the calibration its points stay in the camera's
    frame."""
    clouds = play(dump, None, sim_frames[0])
    assert len(clouds) == 3
    expected = sim_frames[0].camera_frame(sim_frames[0].cloud.xyz)
    np.testing.assert_allclose(clouds[0].xyz, expected, atol=0.02)


def test_raw_disparity_round_trips_within_its_step() -> None:
    depth = np.array([[0.0, 0.5, 1.0, 1.7], [2.5, 4.0, np.nan, 0.2]])
    raw = metres_to_raw(depth)
    assert raw[0, 0] == raw[1, 2] == raw[1, 3] == 2047  # none, NaN, nearer than it measures
    back = raw_to_metres(raw)
    valid = raw < 2047
    assert np.all(np.abs(back[valid] - depth[valid]) <= 0.5 * RAW_STEP * depth[valid] ** 2 * 1.01)
    assert np.all(back[~valid] == 0)


def test_a_dump_with_a_missing_or_wrong_sized_frame_is_refused_naming_it(
    dump: Path, tmp_path: Path
) -> None:
    """fakenect would end the whole process on a missing file, and read past a short one."""
    broken = tmp_path / "dump"
    broken.mkdir()
    names = (dump / "INDEX.txt").read_text().split()
    for name in names:
        (broken / name).write_bytes((dump / name).read_bytes())
    (broken / "INDEX.txt").write_text("\n".join(names) + "\n")
    assert len(read_fakenect_index(broken)) == 3
    first_rgb = broken / names[1]
    first_rgb.write_bytes(first_rgb.read_bytes()[:-3])
    with pytest.raises(ValueError, match=rf"{first_rgb}: a fakenect RGB frame is .* 921600 bytes"):
        KinectSource(np.eye(4), dump=broken)
    first_rgb.unlink()
    with pytest.raises(FileNotFoundError, match=rf"INDEX\.txt:2: no file {first_rgb}"):
        KinectSource(np.eye(4), dump=broken)
    (broken / "INDEX.txt").write_text("depth.pgm\n")
    with pytest.raises(ValueError, match=r"INDEX\.txt:1: not a fakenect frame name"):
        read_fakenect_index(broken)
    with pytest.raises(FileNotFoundError, match="no fakenect dump at"):
        KinectSource(np.eye(4), dump=tmp_path / "nowhere")
    with pytest.raises(ValueError, match=r"a Kinect frame is 640x480"):
        write_fakenect_dump(tmp_path / "small", [(0.0, np.zeros((48, 64)), np.zeros((48, 64, 3)))])


def test_the_live_camera_binds_the_system_libfreenect_and_says_when_no_kinect_is_there() -> None:
    """The same calls on the real library (libusb and all): a Kinect that is not plugged in
    is said, not hung on (number 9: none, whether or not one is plugged in here)."""
    with pytest.raises(RuntimeError, match=r"no Kinect number 9: libfreenect sees \d"):
        KinectSource(np.eye(4), index=9)
