"""Runtime nodes of the hand-to-force path (paper §III-B): the hand tracker and the social force
publisher, talking over any ``Bus``.

``HandTrackerNode`` turns camera frames into ``/hand/position`` (a ``PointStamped``-shaped
message); ``SocialForceNode`` turns an agent's hand positions into ``/social_force/<agent>``.
Each node kind runs as its own process (``cobench node KIND``): its options and run function
are in :mod:`cobench.runtime.nodes.kinds`, and every kind joins the bus and serves through
:mod:`cobench.runtime.nodes.serve`.

The hand tracker (and with it the perception kernels, numba's compile machinery) is imported
on first use, so the nodes that do not track (the task tree manager, the planner, ...) start
without it: a node restarted mid-episode is back sooner.
"""

from typing import TYPE_CHECKING, Any

from cobench.runtime.nodes.messages import (
    HAND_TOPIC,
    EllipseMessage,
    HandPosition,
    Header,
    Point,
    SocialForceMessage,
    Time,
    decode_hand_position,
    decode_social_force,
    social_force_topic,
)
from cobench.runtime.nodes.social_force import SocialForceNode, ellipse_message

if TYPE_CHECKING:
    from cobench.runtime.nodes.hand_tracker import STALE_AFTER, FrameSource, HandTrackerNode

_TRACKER_NAMES = ("STALE_AFTER", "FrameSource", "HandTrackerNode")


def __getattr__(name: str) -> Any:
    """The hand tracker's names, imported when first asked for (see the module doc)."""
    if name in _TRACKER_NAMES:
        from cobench.runtime.nodes import hand_tracker

        return getattr(hand_tracker, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "HAND_TOPIC",
    "STALE_AFTER",
    "EllipseMessage",
    "FrameSource",
    "HandPosition",
    "HandTrackerNode",
    "Header",
    "Point",
    "SocialForceMessage",
    "SocialForceNode",
    "Time",
    "decode_hand_position",
    "decode_social_force",
    "ellipse_message",
    "social_force_topic",
]
