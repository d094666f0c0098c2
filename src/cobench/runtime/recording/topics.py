"""The topics of one episode on the bus, and how a recording keeps each (docs/web.md's table).

``ROS_TYPES`` are the topics written as a standard ROS 2 type in CDR; every other topic is
written as JSON. ``LOSSY_TOPICS`` are high-rate visual streams a live recorder may drop from
when its queue is full (the same ones the rosbridge gateway drops); nothing else is ever
dropped.
"""

from __future__ import annotations

from collections.abc import Mapping

from cobench.runtime.nodes.messages import HAND_TOPIC
from cobench.runtime.recording.cdr import POINT_CLOUD2_TYPE, POINT_STAMPED_TYPE, RosType

WORKBENCH_TOPIC = "/workbench/state"
FORCE_TOPIC = "/social_force/human"
DECISION_TOPIC = "/planner/decision"
OBSERVATION_TOPIC = "/planner/observation"
EVENTS_TOPIC = "/scenario/events"
KINECT_TOPIC = "/kinect/points"
HAND_COMMAND_TOPIC = "/hand/command"
TASK_STATE_TOPIC = "/task_tree/state"
TASK_EVENTS_TOPIC = "/task_tree/events"
CLOCK_TOPIC = "/clock"

EPISODE_TOPICS: tuple[str, ...] = (
    HAND_TOPIC,
    WORKBENCH_TOPIC,
    FORCE_TOPIC,
    DECISION_TOPIC,
    OBSERVATION_TOPIC,
    EVENTS_TOPIC,
    TASK_STATE_TOPIC,
    TASK_EVENTS_TOPIC,
)
"""What a recorded ``cobench run`` publishes and records (``/kinect/points`` too in the demo)."""

DEFAULT_RECORD_TOPICS: tuple[str, ...] = (
    *EPISODE_TOPICS,
    KINECT_TOPIC,
    HAND_COMMAND_TOPIC,
    CLOCK_TOPIC,
)
"""What ``cobench record`` subscribes to unless told otherwise."""

RECORDER_STATUS = "/recorder/status"
"""Served by ``cobench record`` once it records: ``{"file", "topics", "time"}``. A simulator
that must not tick before the recorder listens (``cobench run --distributed --record``) waits
for it."""

ROS_TYPES: Mapping[str, RosType] = {
    HAND_TOPIC: POINT_STAMPED_TYPE,
    HAND_COMMAND_TOPIC: POINT_STAMPED_TYPE,
    KINECT_TOPIC: POINT_CLOUD2_TYPE,
}
"""Topics recorded as a standard ROS 2 type (CDR); the others are JSON channels."""

LOSSY_TOPICS: frozenset[str] = frozenset(
    {HAND_TOPIC, WORKBENCH_TOPIC, FORCE_TOPIC, KINECT_TOPIC, HAND_COMMAND_TOPIC}
)
"""Visual streams a live recorder may drop from when it falls behind; decisions,
observations, events and task tree state are never dropped."""


def is_lossy(topic: str) -> bool:
    """Whether a live recorder may drop from ``topic`` (a visual stream, any agent's force)."""
    return topic in LOSSY_TOPICS or topic.startswith("/social_force/")
