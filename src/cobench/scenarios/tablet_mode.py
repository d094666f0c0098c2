"""The tablet's say in the robot's mode during a live episode: requests on
``/robot/mode/request`` carried out between ticks, and the mode published on ``/robot/mode``
(``docs/roles.md``).

Under the roles policy a request pins the mode (``student``, ``peer``, ``instructor``) or
hands it back to inference (``auto``). Under any other policy the mode is fixed, and every
request is refused. A malformed request is refused with what was expected. A refusal changes
nothing and is said in the published state, so the page can show it.
"""

from __future__ import annotations

import logging
import threading
from typing import Any

import msgspec

from cobench.planning import Mode
from cobench.runtime.bus import Bus, Subscription
from cobench.runtime.clock import stamp_seconds
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.recording.topics import MODE_REQUEST_TOPIC, ROBOT_MODE_TOPIC
from cobench.scenarios.episode import Episode

log = logging.getLogger(__name__)

AUTO = "auto"
"""The request that hands the mode back to inference."""

CHOICES = (*(mode.value for mode in Mode), AUTO)

MAX_REQUEST_BYTES = 1024


class ModeRequest(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``/robot/mode/request``: exactly ``{"mode": "student"|"peer"|"instructor"|"auto"}``."""

    mode: str


class TabletMode:
    """Takes the tablet's mode requests off the bus (any thread) and carries them out in the
    episode's loop (:meth:`apply`, after a tick); publishes the robot's mode when it changes."""

    def __init__(self, episode: Episode, bus: Bus) -> None:
        self._episode = episode
        self._bus = bus
        self._lock = threading.Lock()
        self._pending: list[str | None] = []
        self._refused: str | None = None
        self._published: dict[str, Any] | None = None
        self._subscription: Subscription | None = None

    @property
    def adjustable(self) -> bool:
        """Whether the tablet may set the mode (the roles policy)."""
        return self._episode.role_monitor is not None

    def start(self) -> TabletMode:
        self._subscription = self._bus.subscribe(MODE_REQUEST_TOPIC, self._on_request)
        self.publish()
        return self

    def close(self) -> None:
        if self._subscription is not None:
            self._subscription.close()
            self._subscription = None

    def _on_request(self, payload: bytes) -> None:
        try:
            request = decode(payload, ModeRequest, max_bytes=MAX_REQUEST_BYTES)
        except MessageError as error:
            self._refuse(f'{MODE_REQUEST_TOPIC}: {error}; expected {{"mode": "peer"}}')
            return
        if request.mode not in CHOICES:
            self._refuse(f"mode must be one of {list(CHOICES)}, got {request.mode!r}")
            return
        if not self.adjustable:
            policy = self._episode.config.policy.value
            self._refuse(f"the robot's mode is fixed under the {policy} policy")
            return
        if self._episode.finished:
            self._refuse("the episode has ended")
            return
        with self._lock:
            self._pending.append(None if request.mode == AUTO else request.mode)
            self._refused = None

    def _refuse(self, why: str) -> None:
        log.warning("robot mode request refused: %s", why)
        with self._lock:
            self._refused = why

    def apply(self) -> None:
        """Carry out the requests that came since the last call, then publish the mode if it
        changed. Call it from the episode's loop."""
        with self._lock:
            pending, self._pending = self._pending, []
        for mode in pending:
            self._episode.tell_mode(mode)
        self.publish()

    def state(self) -> dict[str, Any]:
        """The message ``/robot/mode`` carries now."""
        episode = self._episode
        monitor = episode.role_monitor
        robot = episode.robot
        mode = getattr(getattr(robot, "planner", None), "mode", None)
        switches = [] if monitor is None else monitor.switches
        with self._lock:
            refused = self._refused
        return {
            "t": round(stamp_seconds(episode.bench.time), 4),
            "mode": None if mode is None else Mode(mode).value,
            "source": switches[-1].source.value if switches else "start",
            "pinned": bool(monitor is not None and monitor.switcher.pinned),
            "adjustable": monitor is not None,
            "refused": refused,
        }

    def publish(self, *, again: bool = False) -> None:
        """Publish the state if it changed since the last time (``again``: in any case)."""
        state = self.state()
        unchanged = self._published is not None and {**state, "t": 0} == {
            **self._published,
            "t": 0,
        }
        if unchanged and not again:
            return
        self._published = state
        self._bus.publish(ROBOT_MODE_TOPIC, encode(state))


__all__ = ["AUTO", "CHOICES", "ModeRequest", "TabletMode"]
