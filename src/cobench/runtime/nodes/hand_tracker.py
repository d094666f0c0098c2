"""The hand tracker node: camera frames in, ``/hand/position`` out, one message a frame.

Frames come pushed (``on_cloud(cloud)``, e.g. from a camera driver's callback) or pulled
(``step()`` calls ``frame_source()``, e.g. ``bench.camera().capture``). Time is the clouds'
own (``cloud.t``): sim time in simulation, the camera's clock on hardware.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

from cobench.perception import CloudLike, HandTracker
from cobench.runtime.bus import Bus
from cobench.runtime.codec import encode
from cobench.runtime.names import check_name
from cobench.runtime.nodes.hand_history import HandHistory
from cobench.runtime.nodes.messages import HAND_TOPIC, HandPosition, Header, Point, Time

log = logging.getLogger(__name__)

STALE_AFTER = 0.2
"""Seconds without a detection after which the republished point is flagged stale."""

FrameSource = Callable[[], CloudLike | None]
"""Returns the next frame, or None when there is none (yet, or any more)."""


class HandTrackerNode:
    """Tracks the hand in each frame and publishes it on ``topic``.

    Every frame gives one message once the hand has been seen: the detection, or, in a
    frame without one, the last point seen with confidence 0, flagged ``stale`` once the
    last detection is ``stale_after`` s old. Before the first detection nothing is published.
    A malformed or out-of-order cloud is logged and skipped.

    Args:
        bus: where to publish.
        tracker: the tracker (a default ``HandTracker()`` if None).
        frame_source: pulled by ``step()``.
        topic: the topic (default ``/hand/position``).
        stale_after: seconds (cloud time) without a detection before ``stale``.
        frame_id: the header's frame (the clouds' frame: the world).
        history: where each message is also kept, for a node that starts late
            (``cobench.runtime.nodes.hand_history``); None: not kept.
    """

    def __init__(
        self,
        bus: Bus,
        tracker: HandTracker | None = None,
        frame_source: FrameSource | None = None,
        *,
        topic: str = HAND_TOPIC,
        stale_after: float = STALE_AFTER,
        frame_id: str = "world",
        history: HandHistory | None = None,
    ) -> None:
        if not (math.isfinite(stale_after) and stale_after > 0):
            raise ValueError(
                f"stale_after must be a finite number of seconds > 0, got {stale_after!r}"
            )
        self.bus = bus
        self.tracker = HandTracker() if tracker is None else tracker
        self.frame_source = frame_source
        self.topic = check_name(topic)
        self.stale_after = stale_after
        self.frame_id = frame_id
        self.history = history
        self._last_point: Point | None = None
        self._last_detection_t: float | None = None
        self.published = 0
        """Messages published so far."""
        self.dropped = 0
        """Frames skipped as malformed or out of order."""
        self.last: HandPosition | None = None
        """The message of the last frame handled (None for a frame that gave none)."""

    def step(self) -> bool:
        """Pull one frame from ``frame_source`` and handle it; False if it had none.

        ``while node.step(): ...`` plays a recording to its end; the message of the frame (if
        any) is ``node.last``.
        """
        if self.frame_source is None:
            raise RuntimeError("this node has no frame_source; push frames with on_cloud()")
        cloud = self.frame_source()
        if cloud is None:
            return False
        self.on_cloud(cloud)
        return True

    def on_cloud(self, cloud: CloudLike) -> HandPosition | None:
        """Track the hand in ``cloud`` and publish; returns the message (None if none)."""
        self.last = None
        try:
            detection = self.tracker.update(cloud)
        except ValueError as error:
            self.dropped += 1
            log.warning("hand tracker dropped a frame: %s", error)
            return None
        t = float(cloud.t)
        if detection is not None:
            x, y, z = (float(v) for v in detection.position)
            self._last_point = Point(x, y, z)
            self._last_detection_t = t
            message = self._message(t, self._last_point, detection.confidence, False)
        elif self._last_point is None or self._last_detection_t is None:
            return None
        else:
            stale = t - self._last_detection_t >= self.stale_after - 1e-9
            message = self._message(t, self._last_point, 0.0, stale)
        if self.history is not None:
            self.history.add(message)
        self.bus.publish(self.topic, encode(message), lossy=True)
        self.published += 1
        self.last = message
        return message

    def _message(self, t: float, point: Point, confidence: float, stale: bool) -> HandPosition:
        return HandPosition(
            header=Header(stamp=Time.from_seconds(t), frame_id=self.frame_id),
            point=point,
            confidence=min(1.0, max(0.0, float(confidence))),
            stale=stale,
        )
