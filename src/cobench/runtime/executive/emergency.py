"""The emergency stop on the bus: its topics, the arm owner's node, the executive's heartbeat.

Topics (JSON payloads; the rosbridge gateway bridges the first three to pages):

- ``/emergency_stop`` (``std_msgs/Bool``): ``{"data": true}`` engages the stop (source
  ``topic``). ``{"data": false}`` does *not* release it: a node that publishes "not stopped"
  over and over, as ROS e-stop topics often do, must never let the arms go. It is answered
  with a refusal in the state topic.
- ``/emergency_stop/release`` (``std_msgs/String`` carrying JSON): ``{"by": "<person>"}``
  releases the stop, naming the person who does (the pages ask for the name; ``cobench
  estop --release --by NAME``). Without a name it is refused and changes nothing.
- ``/emergency_stop/state`` (``std_msgs/String`` carrying JSON, latched by the gateway): the
  arm owner's latch (:meth:`EStopLatch.snapshot`) with wall-clock times, who owns the arms,
  and the last refused input; published on every change and every ``state_period``.
- ``/executive/heartbeat``: ``{"seq": n, "stamp": wall seconds}`` at 10 Hz from the
  executive (:class:`HeartbeatPublisher`, :class:`HeartbeatThread`). The arm owner times
  each by its own clock when it arrives (no clocks need agree); once one came, losing them
  for the latch's ``heartbeat_timeout`` engages the stop (source ``heartbeat``).

:class:`EmergencyStopNode` is the arm owner's side: it takes these inputs into an
:class:`~cobench.robot.estop.EStopLatch`, checks the heartbeat every ``period`` on a thread
of its own, and publishes the state; the owner's loop obeys the latch
(:class:`~cobench.robot.estop.ArmHold`), or a listener stops the arms at once
(:func:`~cobench.robot.estop.stop_all`). :func:`install_stop_signal` makes ``SIGUSR1`` engage
it (source ``signal``). :class:`StopMirror` is a view of the owner's state for a process
that does not own the arms and is not told the stop by them (a lockstep executive is told it
in each tick request instead).
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

import msgspec

from cobench.robot.estop import EStopLatch, EStopTransition, check_person
from cobench.runtime.bus import Bus, Subscription
from cobench.runtime.codec import MessageError, decode, encode

log = logging.getLogger(__name__)

STOP_TOPIC = "/emergency_stop"
RELEASE_TOPIC = "/emergency_stop/release"
STATE_TOPIC = "/emergency_stop/state"
HEARTBEAT_TOPIC = "/executive/heartbeat"

HEARTBEAT_PERIOD = 0.1
"""Seconds between the executive's heartbeats (10 Hz)."""

CHECK_PERIOD = 0.02
"""Seconds between the arm owner's checks of the heartbeat."""

STATE_PERIOD = 1.0
"""Seconds between publications of the state when nothing changes."""

MAX_INPUT_BYTES = 4096
"""A stop, release or heartbeat payload larger than this is refused."""


class StopMessage(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``/emergency_stop``: exactly ``{"data": bool}`` (``std_msgs/Bool``)."""

    data: bool


class ReleaseMessage(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``/emergency_stop/release``: exactly ``{"by": "<person>"}``."""

    by: str


class HeartbeatMessage(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """``/executive/heartbeat``: its number and the sender's wall-clock time (s)."""

    seq: int
    stamp: float


Input = TypeVar("Input", StopMessage, ReleaseMessage)


def stop_payload() -> bytes:
    """The payload that engages the stop."""
    return encode(StopMessage(True))


def release_payload(by: str) -> bytes:
    """The payload that releases the stop by the person ``by``; ``ValueError`` without one."""
    return encode(ReleaseMessage(check_person(by)))


class EmergencyStopNode:
    """The arm owner's emergency stop on a bus (see the module doc).

    Args:
        bus: where the inputs come and the state goes.
        latch: the latch the owner's arms obey.
        owner: who owns the arms, in the state (``demo``, ``sim``, a robot's name).
        watch_heartbeat: take ``/executive/heartbeat`` into the latch (engage when lost).
        clock: the latch's time base (monotonic seconds).
        wall: wall-clock seconds, for the state's times.
        period: seconds between heartbeat checks.
        state_period: seconds between publications of an unchanged state.
    """

    def __init__(
        self,
        bus: Bus,
        latch: EStopLatch,
        *,
        owner: str,
        watch_heartbeat: bool = True,
        clock: Callable[[], float] = time.monotonic,
        wall: Callable[[], float] = time.time,
        period: float = CHECK_PERIOD,
        state_period: float = STATE_PERIOD,
    ) -> None:
        self.bus = bus
        self.latch = latch
        self.owner = owner
        self.watch_heartbeat = watch_heartbeat
        self.clock = clock
        self.wall = wall
        self.period = period
        self.state_period = state_period
        self._lock = threading.Lock()
        self._since: float | None = wall() if latch.engaged else None
        self._released_at: float | None = None
        self._refused: str | None = None
        self._published = -float("inf")
        self._subscriptions: list[Subscription] = []
        self._unsubscribe: Callable[[], None] | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- lifecycle ----------------------------------------------------------------------

    def start(self) -> EmergencyStopNode:
        """Listen to the inputs, publish the state, check the heartbeat on a thread."""
        self._unsubscribe = self.latch.subscribe(self._changed)
        self._subscriptions = [
            self.bus.subscribe(STOP_TOPIC, self._on_stop),
            self.bus.subscribe(RELEASE_TOPIC, self._on_release),
        ]
        if self.watch_heartbeat:
            self._subscriptions.append(self.bus.subscribe(HEARTBEAT_TOPIC, self._on_heartbeat))
        self.publish_state()
        self._thread = threading.Thread(target=self._watch, name="cobench-estop", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop listening and checking (the latch keeps its state)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for subscription in self._subscriptions:
            subscription.close()
        self._subscriptions = []
        if self._unsubscribe is not None:
            self._unsubscribe()
            self._unsubscribe = None

    def __enter__(self) -> EmergencyStopNode:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- inputs ---------------------------------------------------------------------------

    def engage(self, source: str) -> EStopTransition:
        """Engage the stop now, from ``source``."""
        return self.latch.engage(self.clock(), source)

    def release(self, by: str) -> EStopTransition:
        """Release the stop now by the person ``by``; ``ValueError`` (refused, published in
        the state) without one."""
        try:
            return self.latch.release(self.clock(), by)
        except ValueError as error:
            self._refuse(str(error))
            raise

    def _on_stop(self, payload: bytes) -> None:
        message = self._decode(payload, StopMessage, STOP_TOPIC, '{"data": true}')
        if message is None:
            return
        if message.data:
            self.engage("topic")
        else:
            self._refuse(
                f"{STOP_TOPIC} false does not release the stop: a person releases it on "
                f'{RELEASE_TOPIC} with {{"by": "<name>"}}'
            )

    def _on_release(self, payload: bytes) -> None:
        message = self._decode(payload, ReleaseMessage, RELEASE_TOPIC, '{"by": "<name>"}')
        if message is not None:
            with contextlib.suppress(ValueError):  # refused and published by release()
                self.release(message.by)

    def _decode(self, payload: bytes, kind: type[Input], topic: str, shape: str) -> Input | None:
        """``payload`` as a ``kind``, or None after refusing it (saying what is expected)."""
        try:
            return decode(payload, kind, max_bytes=MAX_INPUT_BYTES)
        except MessageError as error:
            self._refuse(f"{topic}: {error}; expected {shape}")
            return None

    def _on_heartbeat(self, payload: bytes) -> None:
        try:
            decode(payload, HeartbeatMessage, max_bytes=MAX_INPUT_BYTES)
        except MessageError as error:
            log.warning("ignored a malformed heartbeat: %s", error)
            return
        self.latch.heartbeat(self.clock())

    def _refuse(self, why: str) -> None:
        log.warning("emergency stop: %s", why)
        with self._lock:
            self._refused = why
        self.publish_state()

    # -- the state ------------------------------------------------------------------------

    def _changed(self, transition: EStopTransition) -> None:
        with self._lock:
            self._refused = None
            if transition.engaged:
                self._since = self.wall()
            else:
                self._since, self._released_at = None, self.wall()
        if transition.engaged:
            log.warning("emergency stop engaged: %s", transition.reason)
        else:
            log.warning("emergency stop %s", transition.reason)
        self.publish_state()

    def state(self) -> dict[str, Any]:
        """The state message: the latch's snapshot with wall-clock ``since`` and
        ``released_at``, the ``owner``, the ``heartbeat_timeout``, the last ``refused`` input
        (``None`` after a change) and the ``stamp`` it was made at."""
        snapshot = self.latch.snapshot()
        with self._lock:
            return {
                **snapshot,
                "since": self._since if snapshot["engaged"] else None,
                "released_at": self._released_at,
                "owner": self.owner,
                "heartbeat_timeout": self.latch.params.heartbeat_timeout,
                "refused": self._refused,
                "stamp": self.wall(),
            }

    def publish_state(self) -> None:
        """Publish the state now."""
        self._published = self.clock()
        try:
            self.bus.publish(STATE_TOPIC, encode(self.state()))
        except Exception:  # the bus closing under us: the latch still holds
            log.debug("could not publish the emergency stop's state", exc_info=True)

    def _watch(self) -> None:
        while not self._stop.wait(self.period):
            now = self.clock()
            self.latch.check(now)
            if now - self._published >= self.state_period:
                self.publish_state()


class HeartbeatPublisher:
    """The executive's heartbeat: :meth:`beat` publishes at most every ``period`` seconds,
    so a loop may call it at every tick."""

    def __init__(
        self,
        bus: Bus,
        *,
        period: float = HEARTBEAT_PERIOD,
        clock: Callable[[], float] = time.monotonic,
        wall: Callable[[], float] = time.time,
    ) -> None:
        self.bus = bus
        self.period = period
        self.clock = clock
        self.wall = wall
        self.seq = 0
        self._last = -float("inf")

    def beat(self) -> bool:
        """Publish a heartbeat unless one went out less than ``period`` ago; whether it did."""
        now = self.clock()
        if now - self._last < self.period:
            return False
        self._last = now
        self.seq += 1
        self.bus.publish(HEARTBEAT_TOPIC, encode(HeartbeatMessage(self.seq, self.wall())))
        return True


class HeartbeatThread(HeartbeatPublisher):
    """A heartbeat published from a thread of its own every ``period``, for as long as the
    process lives: an executive whose ticks come from elsewhere (the executive node)."""

    def __init__(self, bus: Bus, *, period: float = HEARTBEAT_PERIOD) -> None:
        super().__init__(bus, period=period)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="cobench-heartbeat", daemon=True)

    def start(self) -> HeartbeatThread:
        """Start beating."""
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop beating."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while True:
            try:
                self.beat()
            except Exception:  # the bus closing: the beats end
                log.debug("heartbeat not published", exc_info=True)
                return
            if self._stop.wait(self.period):
                return


class StopMirror:
    """Whether the arm owner's stop is engaged, as its ``/emergency_stop/state`` says: an
    executive in another process holds its arms while it is (the owner holds them anyway)."""

    def __init__(self, bus: Bus) -> None:
        self.engaged = False
        self._subscription = bus.subscribe(STATE_TOPIC, self._on_state)

    def _on_state(self, payload: bytes) -> None:
        try:
            state = decode(payload, max_bytes=MAX_INPUT_BYTES * 4)
        except MessageError:
            return
        if isinstance(state, dict) and isinstance(state.get("engaged"), bool):
            self.engaged = state["engaged"]

    def close(self) -> None:
        """Stop listening."""
        self._subscription.close()


def install_stop_signal(
    engage: Callable[[], object], signum: signal.Signals = signal.SIGUSR1
) -> Callable[[], None]:
    """Make ``signum`` (``SIGUSR1``) call ``engage`` (on a thread of its own, so a handler
    that interrupts the latch's holder cannot wait on its lock); returns the function that
    puts the previous handler back. Outside the main thread nothing is installed."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def handler(number: int, frame: object) -> None:
        threading.Thread(target=engage, name="cobench-estop-signal", daemon=True).start()

    previous = signal.signal(signum, handler)

    def restore() -> None:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signum, previous)

    return restore
