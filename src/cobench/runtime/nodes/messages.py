"""Messages of the hand tracker and social force nodes, as msgspec Structs (JSON on the bus),
and the ROS 2 standard types they are made of.

The ROS types (``Time``, ``Header``, ``Point``, ``PointStamped``) are defined here once for
the bus, the rosbridge gateway and the recorder, as ROS defines them: ``sec`` is an int32, and
a field ROS does not define is refused (``forbid_unknown_fields``). On the bus a stamp is
required (a message without one is bad input, not time 0); the rosbridge gateway fills ROS's
defaults into what a client leaves out before it decodes (``ros_defaults``), as rosbridge
does. A message of ours that holds one may add fields of its own beside it.

``HandPosition`` is shaped like ``geometry_msgs/msg/PointStamped`` (``header`` with a
``builtin_interfaces/Time`` stamp and a ``frame_id``, and ``point``), with two more fields:
``confidence`` (0 when the frame had no detection and the point is the last one seen) and
``stale`` (no detection for ``stale_after`` s). A recorder can write the first two fields as
CDR ``PointStamped`` unchanged.

Decoding checks the schema (types, ranges, finite numbers) and raises ``MessageError``.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

import msgspec

from cobench.runtime.codec import MessageError, decode
from cobench.runtime.names import check_name
from cobench.validation import is_finite_number

HAND_TOPIC = "/hand/position"
"""Where the hand tracker publishes."""

NANOSECONDS = 1_000_000_000


class Time(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``builtin_interfaces/msg/Time``: whole seconds (int32) and nanoseconds [0, 1e9)."""

    sec: Annotated[int, msgspec.Meta(ge=-(2**31), lt=2**31)]
    nanosec: Annotated[int, msgspec.Meta(ge=0, lt=NANOSECONDS)]

    @classmethod
    def from_seconds(cls, t: float) -> Time:
        """The stamp of ``t`` s (rounded to the nanosecond)."""
        if not math.isfinite(t):
            raise ValueError(f"a stamp needs a finite time, got {t!r}")
        sec = math.floor(t)
        nanosec = round((t - sec) * NANOSECONDS)
        if nanosec >= NANOSECONDS:
            sec, nanosec = sec + 1, nanosec - NANOSECONDS
        return cls(int(sec), int(nanosec))

    def seconds(self) -> float:
        """The stamp as float seconds."""
        return self.sec + self.nanosec / NANOSECONDS


class Header(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``std_msgs/msg/Header``."""

    stamp: Time
    frame_id: str = "world"


class Point(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``geometry_msgs/msg/Point`` (m)."""

    x: float
    y: float
    z: float


class PointStamped(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``geometry_msgs/msg/PointStamped``: exactly its two fields."""

    header: Header
    point: Point


def ros_defaults(header: object) -> object:
    """A ``std_msgs/Header`` as a rosbridge client sent it, with ROS's defaults in what it
    left out (stamp 0, ``frame_id`` "world"); anything but a mapping is returned unchanged,
    for the decoder to refuse."""
    if not isinstance(header, dict):
        return header
    filled = {"frame_id": "world", **header}
    stamp = filled.get("stamp", {})
    filled["stamp"] = {"sec": 0, "nanosec": 0, **stamp} if isinstance(stamp, dict) else stamp
    return filled


class PointStampedPayload(msgspec.Struct, frozen=True):
    """A bus payload that holds a ``PointStamped``'s ``header`` and ``point`` (a
    ``HandPosition``, a ``/hand/command``); its other fields are left unread."""

    header: Header
    point: Point


class HandPosition(msgspec.Struct, frozen=True):
    """The hand on ``/hand/position``: a ``PointStamped`` with ``confidence`` and ``stale``.

    ``header.stamp`` is the time of the frame the message was made for; ``point`` is the
    hand's centre in that frame, or, when the frame had no detection, the last one seen
    (then ``confidence`` is 0, and ``stale`` turns true once the last detection is
    ``stale_after`` s old).
    """

    header: Header
    point: Point
    confidence: Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
    stale: bool

    @property
    def t(self) -> float:
        """The stamp in seconds."""
        return self.header.stamp.seconds()

    def position(self) -> tuple[float, float, float]:
        """The point as (x, y, z)."""
        return (self.point.x, self.point.y, self.point.z)


class EllipseMessage(msgspec.Struct, frozen=True):
    """``cobench.socialforce.Ellipse.to_dict()`` with its types."""

    center: list[float]
    axes: list[float]
    rotation: list[list[float]]
    mean: list[float]
    latest: list[float]
    falloff: str = "linear"
    magnitude: float = 1.0


class SocialForceMessage(msgspec.Struct, frozen=True):
    """An agent's social force on ``/social_force/<agent>`` at time ``t`` (None: no force).

    ``newest`` is the stamp of the newest sample the estimate has taken (None: none yet): with
    ``t``, it says exactly which estimate this is (``cobench.runtime.distributed.ForceFeed``
    waits for the one a tick needs)."""

    agent: str
    t: float
    ellipse: EllipseMessage | None
    newest: float | None = None


def social_force_topic(agent: str) -> str:
    """``/social_force/<agent>``; ``ValueError`` if ``agent`` cannot be part of a topic name."""
    return check_name(f"/social_force/{agent}")


def social_force_estimate_service(agent: str) -> str:
    """``/social_force/<agent>/estimate``: one estimate, asked for by its ``(t, newest)``."""
    return check_name(f"/social_force/{agent}/estimate")


class EstimateRequest(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Asks the social force node for its estimate ``(t, newest)``: the window ending at
    ``t`` with the newest sample stamped ``newest`` (None: before any sample)."""

    t: float
    newest: float | None


class EstimateReply(msgspec.Struct, frozen=True):
    """The estimate asked for, or why not.

    Attributes:
        ok: whether ``estimate`` is the one asked for.
        estimate: the estimate (as ``/social_force/<agent>`` carries it).
        error: why not.
        retry: the node may have it later (its samples do not reach ``newest`` yet).
    """

    ok: bool
    estimate: SocialForceMessage | None = None
    error: str = ""
    retry: bool = False


def _finite(values: Any, where: str) -> None:
    if isinstance(values, list):
        for v in values:
            _finite(v, where)
    elif not is_finite_number(values):
        raise MessageError(f"invalid message: {where} must be finite, got {values!r}")


def decode_hand_position(payload: bytes) -> HandPosition:
    """Parse and check a ``/hand/position`` message (``MessageError`` if bad)."""
    return checked_hand_position(decode(payload, HandPosition))


def checked_hand_position(message: HandPosition) -> HandPosition:
    """``message`` if its point is finite (``MessageError`` if not)."""
    _finite([message.point.x, message.point.y, message.point.z], "point")
    return message


def decode_social_force(payload: bytes) -> SocialForceMessage:
    """Parse and check a ``/social_force/<agent>`` message (``MessageError`` if bad)."""
    message = decode(payload, SocialForceMessage)
    _finite(message.t, "t")
    e = message.ellipse
    if e is not None:
        dims = len(e.center)
        if not (
            dims >= 1
            and len(e.axes) == len(e.mean) == len(e.latest) == dims
            and len(e.rotation) == dims
            and all(len(row) == dims for row in e.rotation)
        ):
            raise MessageError("invalid message: the ellipse's vectors and rotation disagree")
        _finite([e.center, e.axes, e.mean, e.latest, *e.rotation, e.magnitude], "ellipse")
    return message
