"""The training service's names on the bus: the state topic, each service, and the request
each service expects (quoted in the error messages that refuse a malformed one)."""

from __future__ import annotations

from cobench.scene import layout

__all__ = [
    "CANCEL",
    "FEATURES",
    "GET",
    "JOG",
    "KEYFRAME",
    "LIST",
    "PLAY",
    "RESET",
    "SAVE",
    "SERVICES",
    "SHOW",
    "STAGE",
    "START",
    "STATE_TOPIC",
    "STOP",
    "UNDO",
    "USAGE",
]

STATE_TOPIC = "/training/state"
"""Where the training bench's state is published (lossy) after each change."""

FEATURES = "/training/features"
START = "/training/start"
JOG = "/training/jog"
KEYFRAME = "/training/keyframe"
UNDO = "/training/undo"
SAVE = "/training/save"
CANCEL = "/training/cancel"
RESET = "/training/reset"
GET = "/training/get"
LIST = "/skills/list"
SHOW = "/skills/show"
PLAY = "/skills/play"
STAGE = "/skills/stage"
STOP = "/skills/stop"

SERVICES = (
    FEATURES,
    START,
    JOG,
    KEYFRAME,
    UNDO,
    SAVE,
    CANCEL,
    RESET,
    GET,
    LIST,
    SHOW,
    PLAY,
    STAGE,
    STOP,
)
"""Every service the training service answers."""

USAGE = {
    FEATURES: "{}",
    START: (
        '{"name": skill name, "arm": one of ' + ", ".join(layout.ARM_NAMES) + ', "features"?: '
        '[feature names from /training/features], "reference"?: block name or null}'
    ),
    JOG: (
        '{"joint": 1..5, "delta": rad} or {"joint": 1..5, "value": rad} or '
        '{"joints": [5 angles, rad]} or {"cartesian": [dx, dy, dz] (m), "across"?: "x" or "y"} '
        'or {"gripper": opening per finger (m)}'
    ),
    KEYFRAME: '{"reference"?: block name or null}',
    UNDO: "{}",
    SAVE: '{"name"?: the name the demonstration was started with}',
    CANCEL: "{}",
    RESET: "{}",
    GET: "{}",
    LIST: "{}",
    SHOW: '{"name": skill name}',
    PLAY: '{"name": skill name, "arm"?: ' + " or ".join(layout.ARM_NAMES) + "}",
    STAGE: (
        '{"name": skill name, "repetitions": integer >= 0, "arm"?: '
        + " or ".join(layout.ARM_NAMES)
        + "}"
    ),
    STOP: "{}",
}
"""The request each service expects, for error messages."""
