"""Runtime nodes of the hand-to-force path (paper §III-B): the hand tracker and the social force
publisher, talking over any ``Bus``.

``HandTrackerNode`` turns camera frames into ``/hand/position`` (a ``PointStamped``-shaped
message); ``SocialForceNode`` turns an agent's hand positions into ``/social_force/<agent>``.
"""

from cobench.runtime.nodes.hand_tracker import STALE_AFTER, FrameSource, HandTrackerNode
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
