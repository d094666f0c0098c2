"""The ROS 2 camera source against a real rosbridge server: this project's gateway serves the
bus topic ``/kinect/points`` as ``sensor_msgs/PointCloud2`` (base64 data, as rosbridge
sends ``uint8[]``), the simulated Kinect's cloud is published there, and the source receives
the same points through roslibpy."""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from prochelpers import free_port, wait_for

from cobench.perception.ros_source import RosCloudSource
from cobench.runtime import InProcessBus
from cobench.runtime.codec import encode
from cobench.runtime.rosbridge.gateway import RosbridgeGateway, RosbridgeServer

if TYPE_CHECKING:
    from conftest import SimFrame  # the sim_frames fixture's frames

TOPIC = "/kinect/points"
POINTS = 20_000
"""Points of the simulated cloud sent (its JSON on the bus is a few MB)."""


@pytest.fixture
def server() -> Iterator[tuple[InProcessBus, RosbridgeGateway, RosbridgeServer]]:
    bus = InProcessBus()
    try:
        with (
            RosbridgeGateway(bus, queue_size=8) as gateway,
            RosbridgeServer(gateway, port=0, close_timeout=0.2) as server,
        ):
            yield bus, gateway, server
    finally:
        bus.close()


def subscribed(gateway: RosbridgeGateway) -> bool:
    return any(TOPIC in s.subscriptions for s in gateway.client_stats() if s.open)


def kinect_message(xyz: np.ndarray, rgb: np.ndarray, t: float) -> dict[str, Any]:
    """The bus's ``/kinect/points`` message (as the recorder's publisher sends it)."""
    return {
        "t": t,
        "frame_id": "world",
        "points": xyz.astype(np.float64).tolist(),
        "colors": rgb.astype(int).tolist(),
    }


def test_the_source_receives_the_simulated_kinects_cloud_through_rosbridge(
    server: tuple[InProcessBus, RosbridgeGateway, RosbridgeServer], sim_frames: list[SimFrame]
) -> None:
    bus, gateway, rosbridge = server
    frame = sim_frames[0]
    rows = np.random.default_rng(0).choice(len(frame.cloud), POINTS, replace=False)
    xyz, rgb = frame.cloud.xyz[rows], frame.cloud.rgb[rows]
    source = RosCloudSource(f"ws://127.0.0.1:{rosbridge.port}", TOPIC)
    try:
        wait_for(lambda: subscribed(gateway), 10.0, "the source's subscription")
        bus.publish(TOPIC, encode(kinect_message(xyz, rgb, 12.25)), lossy=True)
        cloud = source()
    finally:
        source.close()
    assert cloud is not None
    assert (cloud.t, cloud.frame) == (12.25, "world")
    np.testing.assert_allclose(cloud.xyz, xyz, atol=1e-6)
    assert np.array_equal(cloud.rgb, rgb)


def test_a_cloud_in_the_cameras_frame_is_placed_by_the_calibration(
    server: tuple[InProcessBus, RosbridgeGateway, RosbridgeServer], sim_frames: list[SimFrame]
) -> None:
    bus, gateway, rosbridge = server
    frame = sim_frames[1]
    world = frame.cloud.xyz[:: len(frame.cloud) // 5000]
    in_camera = frame.camera_frame(world).astype(np.float32)
    source = RosCloudSource(f"ws://127.0.0.1:{rosbridge.port}", TOPIC, frame.camera_to_world)
    try:
        wait_for(lambda: subscribed(gateway), 10.0, "the source's subscription")
        colours = np.zeros(in_camera.shape, dtype=np.uint8)
        bus.publish(TOPIC, encode(kinect_message(in_camera, colours, 3.0)), lossy=True)
        cloud = source()
    finally:
        source.close()
    assert cloud is not None
    assert cloud.t == 3.0
    np.testing.assert_allclose(cloud.xyz, world, atol=1e-5)


def test_no_server_or_no_cloud_is_said(
    server: tuple[InProcessBus, RosbridgeGateway, RosbridgeServer],
) -> None:
    with pytest.raises(ConnectionError, match=r"no rosbridge server answered at ws://127\.0\.0\.1"):
        RosCloudSource(f"ws://127.0.0.1:{free_port()}", TOPIC, connect_timeout=1.0)
    _, _, rosbridge = server
    source = RosCloudSource(f"ws://127.0.0.1:{rosbridge.port}", TOPIC, timeout=0.3)
    try:
        with pytest.raises(
            TimeoutError, match=rf"no sensor_msgs/PointCloud2 on {TOPIC} from ws://"
        ):
            source()
    finally:
        source.close()
    assert source() is None  # closed
