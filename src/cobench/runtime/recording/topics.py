"""The topics of one episode on the bus, and how a recording keeps each (docs/web.md's table).

``ROS_TYPES`` are the topics written as a ROS 2 type in CDR (standard types, and cobench's
own ``cobench_msgs``); every other topic is written as JSON. The typed topics besides the
hand and the Kinect are published next to the JSON topics the pages read, with the same
information in the ROS message's shape (:mod:`.shapes`). ``LOSSY_TOPICS`` are high-rate
visual streams a live recorder may drop from when its queue is full (the same ones the
rosbridge gateway drops); nothing else is ever dropped.
"""

from __future__ import annotations

from collections.abc import Mapping

import msgspec

from cobench.runtime.nodes.messages import HAND_TOPIC
from cobench.runtime.recording.rostypes import (
    DECISION_TYPE,
    ELLIPSE_TYPE,
    JOINT_STATE_TYPE,
    MARKER_ARRAY_TYPE,
    POINT_CLOUD2_TYPE,
    POINT_STAMPED_TYPE,
    TASK_TREE_TYPE,
    TF_MESSAGE_TYPE,
    RosType,
)

WORKBENCH_TOPIC = "/workbench/state"
FORCE_TOPIC = "/social_force/human"
ROBOT_FORCE_TOPIC = "/social_force/robot"
"""Each arm's own social force, from its TCP's motion (:mod:`.robot_force`): ``{"t", "arms":
{arm: Ellipse.to_dict() or null}}``, null while the arm has not moved within the window;
published with ``/social_force/human`` (lossy, by its prefix)."""
DECISION_TOPIC = "/planner/decision"
OBSERVATION_TOPIC = "/planner/observation"
EVENTS_TOPIC = "/scenario/events"
KINECT_TOPIC = "/kinect/points"
HAND_COMMAND_TOPIC = "/hand/command"
TASK_STATE_TOPIC = "/task_tree/state"
TASK_EVENTS_TOPIC = "/task_tree/events"
CLOCK_TOPIC = "/clock"
JOINT_STATES_TOPIC = "/joint_states"
TF_TOPIC = "/tf"
FORCE_MARKER_TOPIC = FORCE_TOPIC + "/marker"
ELLIPSE_TOPIC = FORCE_TOPIC + "/ellipse"
DECISION_MSG_TOPIC = DECISION_TOPIC + "/typed"
TASK_TREE_MSG_TOPIC = TASK_STATE_TOPIC + "/typed"
INTENT_TOPIC = "/intent/human"
"""The robot's belief about which role the person heads for (peer mode) or which ready step
the instructor points at (student mode): the JSON of
``cobench.planning.intent.belief_message`` (``{"t", "agent", "probabilities",
"most_likely"}``), published by the demo and by the planner node (both modes) with each new
belief."""

ROBOT_MODE_TOPIC = "/robot/mode"
"""The robot's mode in the demo: ``{"t", "mode", "source", "pinned", "adjustable",
"refused"}`` (``adjustable``: whether the tablet may set it, under the roles policy;
``refused``: why the last request was refused, or null), published at each change."""

MODE_REQUEST_TOPIC = "/robot/mode/request"
"""The tablet's choice of the robot's mode: ``{"mode": "student"|"peer"|"instructor"}``, or
``{"mode": "auto"}`` to hand it back to inference (the roles policy only)."""

TYPED_TOPICS: tuple[str, ...] = (
    JOINT_STATES_TOPIC,
    TF_TOPIC,
    FORCE_MARKER_TOPIC,
    ELLIPSE_TOPIC,
    DECISION_MSG_TOPIC,
    TASK_TREE_MSG_TOPIC,
)
"""The episode's topics in a ROS 2 type of their own, published next to the JSON ones."""

EPISODE_TOPICS: tuple[str, ...] = (
    HAND_TOPIC,
    WORKBENCH_TOPIC,
    FORCE_TOPIC,
    ROBOT_FORCE_TOPIC,
    DECISION_TOPIC,
    OBSERVATION_TOPIC,
    EVENTS_TOPIC,
    TASK_STATE_TOPIC,
    TASK_EVENTS_TOPIC,
    *TYPED_TOPICS,
)
"""What a recorded ``cobench run`` publishes and records (``/kinect/points`` too in the demo)."""

DEFAULT_RECORD_TOPICS: tuple[str, ...] = (
    *EPISODE_TOPICS,
    INTENT_TOPIC,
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
    JOINT_STATES_TOPIC: JOINT_STATE_TYPE,
    TF_TOPIC: TF_MESSAGE_TYPE,
    FORCE_MARKER_TOPIC: MARKER_ARRAY_TYPE,
    ELLIPSE_TOPIC: ELLIPSE_TYPE,
    DECISION_MSG_TOPIC: DECISION_TYPE,
    TASK_TREE_MSG_TOPIC: TASK_TREE_TYPE,
}
"""Topics recorded as a ROS 2 type (CDR); the others are JSON channels."""

LOSSY_TOPICS: frozenset[str] = frozenset(
    {
        HAND_TOPIC,
        WORKBENCH_TOPIC,
        FORCE_TOPIC,
        KINECT_TOPIC,
        HAND_COMMAND_TOPIC,
        JOINT_STATES_TOPIC,
        TF_TOPIC,
        INTENT_TOPIC,
    }
)
"""Visual streams a live recorder may drop from when it falls behind (the social force's
typed topics too, by their prefix; the intent belief, drawn as bars); decisions,
observations, events and task tree state are never dropped."""


def is_lossy(topic: str) -> bool:
    """Whether a live recorder may drop from ``topic`` (a visual stream, any agent's force)."""
    return topic in LOSSY_TOPICS or topic.startswith("/social_force/")


def json_schema_name(topic: str) -> str:
    """The schema name of a JSON channel: ``cobench.workbench.state`` for ``/workbench/state``."""
    return "cobench" + topic.replace("/", ".")


def json_schema(topic: str) -> bytes:
    """A minimal JSON schema for a JSON channel: an object (what every cobench topic carries)."""
    return msgspec.json.encode(
        {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": topic,
            "type": "object",
        }
    )
