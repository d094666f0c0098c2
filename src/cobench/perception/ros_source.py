"""A ``sensor_msgs/PointCloud2`` topic of a running ROS 2 system as a ``CameraSource``,
through its rosbridge server (``ros2 launch rosbridge_server rosbridge_websocket_launch.xml``)
and ``roslibpy``.

rosbridge sends each message as JSON, its ``uint8[]`` data in base64; ``pointcloud2_to_cloud``
decodes it as it decodes a recorded one (float x, y, z and a packed rgb field; NaN points
dropped; the time is the header's stamp). The subscription asks rosbridge to keep only the
newest message for a slow reader (``queue_length`` 1), and the source keeps only the newest
it has received: the tracker always sees the latest cloud, never a backlog. A full 640x480
cloud is about 13 MB of JSON, a few a second over loopback: subscribe to a downsampled topic
(a voxel grid filter) for more.

Needs the ``ros`` extra: ``pip install 'cobench[ros]'`` (``roslibpy``).
"""

from __future__ import annotations

import threading
import time
from typing import Any

from numpy.typing import ArrayLike

from cobench.perception.camera_source import import_extra
from cobench.perception.cloud import PointCloud, check_transform
from cobench.perception.mcap_source import pointcloud2_to_cloud

MESSAGE_TYPE = "sensor_msgs/PointCloud2"
"""As both ROS 1 and ROS 2 rosbridge servers take it."""

CONNECT_TIMEOUT = 10.0
FRAME_TIMEOUT = 10.0
"""Seconds without a message after which the topic is taken to have stopped."""


def import_roslibpy() -> Any:
    """roslibpy; ``MissingExtraError`` naming the ``ros`` extra when it is missing."""
    return import_extra("roslibpy", "ros", "the ROS 2 camera (--camera ros:URL/TOPIC)")


class RosCloudSource:
    """The newest cloud of a ``PointCloud2`` topic from a rosbridge server.

    Args:
        url: the rosbridge server, ``ws://HOST:PORT`` (or ``wss://``).
        topic: the ``PointCloud2`` topic.
        camera_to_world: moves the points into the world (table) frame (None: they are in it
            already, e.g. a driver publishing in a calibrated TF frame).
        timeout: seconds to wait for a message before ``TimeoutError``.
        connect_timeout: seconds to wait for the server before ``ConnectionError``.
    """

    def __init__(
        self,
        url: str,
        topic: str,
        camera_to_world: ArrayLike | None = None,
        *,
        timeout: float = FRAME_TIMEOUT,
        connect_timeout: float = CONNECT_TIMEOUT,
    ) -> None:
        roslibpy = import_roslibpy()
        self.url, self.topic, self.timeout = url, topic, timeout
        self.camera_to_world = check_transform(camera_to_world)
        self._newest: Any = None
        self._arrived = threading.Condition()
        self._closed = False
        self._ros = roslibpy.Ros(url)  # with no port, roslibpy takes the host as the URL
        try:
            self._ros.run(timeout=connect_timeout)
        except Exception as error:
            self._stop_trying()
            raise ConnectionError(f"no rosbridge server answered at {url} ({error})") from None
        self._subscription = roslibpy.Topic(self._ros, topic, MESSAGE_TYPE, queue_length=1)
        self._subscription.subscribe(self._receive)

    def _receive(self, message: Any) -> None:
        with self._arrived:
            self._newest = message
            self._arrived.notify_all()

    def __call__(self) -> PointCloud | None:
        """The newest cloud not yet returned (waiting for one); None once closed;
        ``TimeoutError`` if none comes for ``timeout`` seconds. A message that is not a
        colour cloud raises ``ValueError`` saying why."""
        deadline = time.monotonic() + self.timeout
        with self._arrived:
            while self._newest is None and not self._closed:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(
                        f"no {MESSAGE_TYPE} on {self.topic} from {self.url} in {self.timeout} s"
                    )
                self._arrived.wait(left)
            message, self._newest = self._newest, None
        if message is None:
            return None
        return pointcloud2_to_cloud(dict(message), self.camera_to_world)

    def _stop_trying(self) -> None:
        """roslibpy's Twisted transport reconnects for ever; a closed source stops it."""
        stop = getattr(self._ros.factory, "stopTrying", None)
        if callable(stop):
            stop()

    def close(self) -> None:
        """Unsubscribe and disconnect (once)."""
        with self._arrived:
            if self._closed:
                return
            self._closed = True
            self._arrived.notify_all()
        self._subscription.unsubscribe()
        self._stop_trying()
        self._ros.close()
