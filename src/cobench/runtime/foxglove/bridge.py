"""``FoxgloveBridge``: the bus's topics live in Foxglove, over the Foxglove WebSocket protocol.

Foxglove (the app robotics labs open to look at a running system) connects to
``ws://127.0.0.1:8765`` and sees the channels a recording holds, with the same schemas: the
typed topics (``/joint_states``, ``/tf``, the force's ``MarkerArray``, the hand's
``PointStamped``, the Kinect's ``PointCloud2``, ``cobench_msgs``) in CDR with their ``ros2msg``
definitions, the others as JSON. One channel more, ``/workbench/scene``, is the workbench as a
3-D scene (``foxglove.SceneUpdate``: :mod:`.scene`), and the simulated time is broadcast so
Foxglove's clock follows the episode rather than the wall (back to 0 when a new one starts).

The server is foxglove-sdk's (its protocol, status messages and per-client queues): a client
that subscribes to a channel that does not exist, or sends something that is not the
protocol, gets the protocol's error status and the others are served on. A message is
converted only while some client subscribes to its channel (the workbench state and the force,
which make the scene and the clock, are always read); one that does not fit its type is
counted and skipped (a warning per topic), like the recorder's.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Iterable, Mapping
from typing import Any

from cobench.runtime.bus import Bus, Subscription
from cobench.runtime.codec import MessageError, decode
from cobench.runtime.foxglove._sdk import sdk
from cobench.runtime.foxglove.scene import scene_update
from cobench.runtime.recording.rostypes import RosType
from cobench.runtime.recording.topics import (
    DEFAULT_RECORD_TOPICS,
    FORCE_TOPIC,
    ROS_TYPES,
    WORKBENCH_TOPIC,
    json_schema,
    json_schema_name,
)

log = logging.getLogger(__name__)

DEFAULT_PORT = 8765
"""Foxglove's default WebSocket port."""

SCENE_TOPIC = "/workbench/scene"
"""The 3-D scene channel (``foxglove.SceneUpdate``)."""

_MAX_TIME = 2.0**32
"""Seconds a Foxglove time can hold (its ``sec`` is a uint32)."""


class FoxgloveBridge:
    """Serves ``topics`` of ``bus`` (and the 3-D scene) to Foxglove clients at ``host:port``.

    Args:
        bus: where the topics are published.
        topics: what to serve (default: what ``cobench record`` records).
        host: the address to listen on (loopback unless told).
        port: the port (0: any free one; :attr:`port` says which).
        ros_types: topic -> the ROS 2 type it is served as (default: as recorded).
        name: the server's name, shown by Foxglove.
    """

    def __init__(
        self,
        bus: Bus,
        *,
        topics: Iterable[str] = DEFAULT_RECORD_TOPICS,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        ros_types: Mapping[str, RosType] | None = None,
        name: str = "cobench",
    ) -> None:
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"the Foxglove port must be 0 to 65535, got {port!r}")
        self.bus = bus
        self.topics = tuple(dict.fromkeys(topics))
        self.host = host
        self.requested_port = port
        self.name = name
        self._types = dict(ROS_TYPES if ros_types is None else ros_types)
        self._lock = threading.Lock()
        self._force: Mapping[str, Any] | None = None
        self._last_time_ns = -1
        self._subscriptions: list[Subscription] = []
        self._server: Any = None
        self._channels: dict[str, Any] = {}
        self._scene: Any = None
        self._context: Any = None
        self.invalid: Counter[str] = Counter()
        """Messages skipped because they did not fit their topic's type, per topic."""

    # -- lifecycle --------------------------------------------------------------------------

    def start(self) -> FoxgloveBridge:
        """Open the channels, start the server, subscribe to the bus; ``OSError`` if the port
        is taken."""
        foxglove = sdk()
        context = self._context = foxglove.Context()  # kept: the channels live while it does
        for topic in self.topics:
            self._channels[topic] = self._channel(foxglove, context, topic)
        self._scene = foxglove.channels.SceneUpdateChannel(SCENE_TOPIC, context=context)
        try:
            self._server = foxglove.start_server(
                name=self.name,
                host=self.host,
                port=self.requested_port,
                context=context,
                capabilities=[foxglove.Capability.Time],
            )
        except RuntimeError as error:  # the SDK reports a taken port as a RuntimeError
            raise OSError(
                f"cannot serve Foxglove on {self.host}:{self.requested_port}: {error}"
            ) from None
        try:
            for topic in self.topics:
                self._subscriptions.append(self.bus.subscribe(topic, self._receiver(topic)))
        except BaseException:
            self.stop()
            raise
        return self

    def _channel(self, foxglove: Any, context: Any, topic: str) -> Any:
        ros_type = self._types.get(topic)
        if ros_type is not None:
            schema = foxglove.Schema(
                name=ros_type.name, encoding="ros2msg", data=ros_type.msgdef.encode()
            )
            return foxglove.Channel(topic, schema=schema, message_encoding="cdr", context=context)
        schema = foxglove.Schema(
            name=json_schema_name(topic), encoding="jsonschema", data=json_schema(topic)
        )
        return foxglove.Channel(topic, schema=schema, message_encoding="json", context=context)

    @property
    def port(self) -> int:
        """The port the server listens on (after :meth:`start`)."""
        if self._server is None:
            raise RuntimeError("the Foxglove bridge is not started")
        return int(self._server.port)

    @property
    def url(self) -> str:
        """Where Foxglove connects: ``ws://HOST:PORT``."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def stop(self) -> None:
        """Unsubscribe and stop serving (idempotent)."""
        for subscription in self._subscriptions:
            subscription.close()
        self._subscriptions = []
        if self._server is not None:
            self._server.stop()
            self._server = None

    def __enter__(self) -> FoxgloveBridge:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- messages (bus threads) -------------------------------------------------------------

    def _receiver(self, topic: str) -> Any:
        channel = self._channels[topic]
        ros_type = self._types.get(topic)
        state = topic in (WORKBENCH_TOPIC, FORCE_TOPIC)  # the scene and the clock come from these

        def receive(payload: bytes) -> None:
            try:
                if state:
                    self._on_state(topic, payload)  # reads it, so it is JSON
                if not channel.has_sinks():
                    return
                if ros_type is None:
                    if not state:
                        decode(payload)  # only JSON goes out on a JSON channel
                    channel.log(payload, log_time=self._now_ns())
                    return
                message = ros_type.convert(payload)
                stamp = self._now_ns() if message.stamp_ns is None else message.stamp_ns
                channel.log(message.data, log_time=stamp)
            except MessageError as error:
                self._skip(topic, error)

        return receive

    def _now_ns(self) -> int:
        """The episode's time (its latest workbench state), or the wall's before there is one."""
        with self._lock:
            last = self._last_time_ns
        return last if last >= 0 else time.time_ns()

    def _on_state(self, topic: str, payload: bytes) -> None:
        """Keep the latest force; draw the scene and move the clock on each workbench state."""
        message = decode(payload)
        if not isinstance(message, Mapping):
            raise MessageError(f"{topic} must carry a JSON object, got {type(message).__name__}")
        if topic == FORCE_TOPIC:
            with self._lock:
                self._force = message
            return
        t = message.get("t")
        if isinstance(t, bool) or not isinstance(t, int | float) or not 0 <= t < _MAX_TIME:
            raise MessageError(f"{topic} needs a time 't' of 0 to 2**32 s, got {t!r}")
        stamp = round(t * 1e9)
        with self._lock:
            force = self._force
            server = self._server
            moved = stamp != self._last_time_ns
            self._last_time_ns = stamp  # back, too: a new episode starts again at 0
        if server is not None and moved:
            server.broadcast_time(stamp)
        if self._scene is not None and self._scene.has_sinks():
            self._scene.log(scene_update(message, force, stamp), log_time=stamp)

    def _skip(self, topic: str, error: MessageError) -> None:
        with self._lock:
            self.invalid[topic] += 1
            first = self.invalid[topic] == 1
        if first:
            log.warning("Foxglove bridge: skipped a message on %s: %s", topic, error)
