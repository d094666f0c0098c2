"""The MCAP camera path: PointCloud2 decoding, and recordings written and read back."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import numpy as np
import pytest

from cobench.perception import HandTracker, PointCloud, Scene, synthetic_cloud
from cobench.perception import mcap_source as ms

# An overhead camera 1.7 m up looking straight down (its z along the world's -z).
CAMERA_TO_WORLD = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, -0.05], [0.0, 0.0, -1.0, 1.7], [0.0, 0.0, 0.0, 1.0]]
)


def small_cloud(t: float = 0.5) -> PointCloud:
    xyz = np.array([[0.1, 0.2, 0.3], [-0.1, 0.0, 0.05], [0.0, 0.0, 0.0]], dtype=np.float32)
    rgb = np.array([[255, 0, 0], [1, 2, 3], [242, 217, 26]], dtype=np.uint8)
    return PointCloud(xyz, rgb, t)


def test_message_round_trip_through_the_camera_frame() -> None:
    cloud = small_cloud()
    message = ms.cloud_to_pointcloud2(cloud, np.linalg.inv(CAMERA_TO_WORLD))
    back = ms.pointcloud2_to_cloud(message, CAMERA_TO_WORLD)
    assert np.allclose(back.xyz, cloud.xyz, atol=1e-6)
    assert np.array_equal(back.rgb, cloud.rgb)
    assert back.t == pytest.approx(0.5)
    assert back.frame == "camera"


def test_decodes_big_endian_padded_rows_float64_and_uint32_rgba_and_drops_nan() -> None:
    dtype = np.dtype(
        {
            "names": ["x", "y", "z", "rgba"],
            "formats": [">f8", ">f8", ">f8", ">u4"],
            "offsets": [0, 8, 16, 28],
            "itemsize": 32,
        }
    )
    points = np.zeros(4, dtype=dtype)
    points["x"] = [0.0, 1.0, np.nan, 2.0]
    points["y"] = [0.5, 0.5, 0.5, 0.5]
    points["z"] = [1.0, 1.0, 1.0, 1.0]
    points["rgba"] = [0xFF112233, 0xFF445566, 0, 0xFF778899]
    rows = points.tobytes()
    padded = rows[:64] + b"\0" * 8 + rows[64:] + b"\0" * 8  # 2 rows of 2, 8 bytes of padding

    def field(name: str, offset: int, datatype: int) -> dict[str, object]:
        return {"name": name, "offset": offset, "datatype": datatype, "count": 1}

    message = {
        "header": {"stamp": {"sec": 3, "nanosec": 500_000_000}, "frame_id": "kinect"},
        "height": 2,
        "width": 2,
        "fields": [field("x", 0, 8), field("y", 8, 8), field("z", 16, 8), field("rgba", 28, 6)],
        "is_bigendian": True,
        "point_step": 32,
        "row_step": 72,
        "data": padded,
        "is_dense": False,
    }
    cloud = ms.pointcloud2_to_cloud(message)
    assert cloud.t == 3.5
    assert cloud.frame == "kinect"
    assert np.allclose(cloud.xyz, [[0.0, 0.5, 1.0], [1.0, 0.5, 1.0], [2.0, 0.5, 1.0]])
    assert cloud.rgb.tolist() == [[0x11, 0x22, 0x33], [0x44, 0x55, 0x66], [0x77, 0x88, 0x99]]


def test_decoding_says_what_is_missing() -> None:
    message = ms.cloud_to_pointcloud2(small_cloud())
    no_colour = dict(message, fields=message["fields"][:3])
    with pytest.raises(ValueError, match="'rgb' or 'rgba'"):
        ms.pointcloud2_to_cloud(no_colour)
    no_z = dict(message, fields=[f for f in message["fields"] if f["name"] != "z"])
    with pytest.raises(ValueError, match="no 'z' field"):
        ms.pointcloud2_to_cloud(no_z)
    short = dict(message, data=message["data"][:10])
    with pytest.raises(ValueError, match="bytes"):
        ms.pointcloud2_to_cloud(short)
    with pytest.raises(ValueError, match="4x4"):
        ms.pointcloud2_to_cloud(message, np.eye(3))
    with pytest.raises(ValueError, match="orthonormal"):
        ms.pointcloud2_to_cloud(message, np.diag([2.0, 1.0, 1.0, 1.0]))


def test_missing_packages_give_an_install_hint(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    real = importlib.import_module

    def without_mcap(name: str, *args: object) -> object:
        if name.startswith("mcap"):
            raise ImportError(f"No module named {name!r}")
        return real(name, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(importlib, "import_module", without_mcap)
    with pytest.raises(
        ImportError, match=re.escape("pip install 'mcap>=1.2' 'mcap-ros2-support>=0.5'")
    ):
        list(ms.read_pointclouds(tmp_path / "x.mcap"))
    with pytest.raises(ImportError, match="mcap-ros2-support"):
        ms.write_pointclouds(tmp_path / "y.mcap", [small_cloud()])


def test_recording_written_and_read_back_feeds_the_tracker(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    path = [(-0.2 + 0.02 * k, -0.1, 0.1) for k in range(4)]
    clouds = [synthetic_cloud(Scene(gloves=(p,)), k / 30, rng) for k, p in enumerate(path)]
    recording = tmp_path / "clouds.mcap"
    written = ms.write_pointclouds(
        recording, clouds, "/camera/points", np.linalg.inv(CAMERA_TO_WORLD), "camera_link"
    )
    assert written == 4
    read = list(ms.read_pointclouds(recording, "/camera/points", CAMERA_TO_WORLD))
    assert [c.t for c in read] == pytest.approx([c.t for c in clouds])
    for got, sent in zip(read, clouds, strict=True):
        assert got.frame == "camera_link"
        assert np.allclose(got.xyz, sent.xyz, atol=1e-5)
        assert np.array_equal(got.rgb, sent.rgb)
    assert list(ms.read_pointclouds(recording, "/other/topic")) == []
    source = ms.McapCloudSource(recording, "/camera/points", CAMERA_TO_WORLD)
    tracker = HandTracker()
    for truth in path:
        cloud = source()
        assert cloud is not None
        detection = tracker.update(cloud)
        assert detection is not None
        assert np.allclose(detection.position[:2], truth[:2], atol=0.004)
    assert source() is None
    source.close()
    with pytest.raises(FileNotFoundError):
        ms.McapCloudSource(tmp_path / "missing.mcap")
