"""The emergency stop: a latch every arm obeys, engaged by anyone, released only by a person.

:class:`EStopLatch` is the stop's state, pure and in explicit time (the caller says what time
it is, in one time base of its choosing: a monotonic wall clock on a bus, simulated time in
a test). Anything may engage it (a button, a key, a topic, a signal, a lost heartbeat); it
then holds until a person releases it by name: a release without one is refused and changes
nothing, so no program (a node publishing "not stopped" in a loop, a restarted executive)
lets the arms go by itself. It also watches the executive's heartbeat: once one was seen,
a :meth:`~EStopLatch.check` finding the newest older than the timeout engages the stop.
Every call returns an :class:`EStopTransition` saying what it found and did.

A bus callback may engage the latch while the arm owner's loop reads it, so every method
takes the latch's lock; listeners (:meth:`EStopLatch.subscribe`) are called after it is let
go, in the thread that made the change.

Arms obey it two ways. :func:`stop_all` calls ``stop()`` on every arm, going on past one that
raises, and reports which failed: what an owner does the moment the stop engages (an owner
whose arms take commands from any thread, such as a driver over ROS, calls it from a
listener). :class:`ArmHold` is what an owner that steps its arms in a loop does before each
step: it stops every arm on a new engagement and, while engaged, puts back the hold of any
arm whose commanded trajectory was changed since (an executive in another process may still
send commands), so the arms stay where they stopped whatever they are told.
"""

from __future__ import annotations

import enum
import logging
import math
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from cobench.robot.command_state import CommandState
from cobench.robot.controller import ArmController

log = logging.getLogger(__name__)

__all__ = [
    "ArmHold",
    "EStopLatch",
    "EStopParams",
    "EStopState",
    "EStopTransition",
    "HoldChange",
    "StopReport",
    "check_person",
    "stop_all",
]

MAX_LABEL = 64
"""The longest source or person's name (characters)."""


class EStopState(enum.Enum):
    """Whether the stop holds the arms."""

    RELEASED = "released"
    ENGAGED = "engaged"


@dataclass(frozen=True, slots=True)
class EStopParams:
    """How the latch watches the executive.

    Attributes:
        heartbeat_timeout: seconds without a heartbeat after which :meth:`EStopLatch.check`
            engages the stop (source ``heartbeat``).
    """

    heartbeat_timeout: float = 0.5

    def __post_init__(self) -> None:
        timeout = self.heartbeat_timeout
        if isinstance(timeout, bool) or not isinstance(timeout, int | float):
            raise ValueError(f"heartbeat_timeout must be a number of seconds, got {timeout!r}")
        if not (math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"heartbeat_timeout must be finite and > 0 s, got {timeout!r}")


@dataclass(frozen=True, slots=True)
class EStopTransition:
    """What one call to the latch found and did.

    Attributes:
        op: the call: ``engage``, ``release``, ``heartbeat`` or ``check``.
        state: the latch's state after the call.
        changed: whether the call changed the state.
        t: the time given to the call.
        source: what engaged the stop now holding (``None`` while released).
        by: for a release that happened, who released it.
        reason: the verdict in words.
    """

    op: str
    state: EStopState
    changed: bool
    t: float
    source: str | None
    by: str | None
    reason: str

    @property
    def engaged(self) -> bool:
        """Whether the stop holds after the call."""
        return self.state is EStopState.ENGAGED


Listener = Callable[[EStopTransition], object]
"""Called with every transition that changed the latch's state."""


def _check_time(t: float, op: str) -> float:
    if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
        raise ValueError(f"{op}: the time must be a finite number of seconds, got {t!r}")
    return float(t)


def _check_label(value: object, what: str, op: str) -> str:
    if not isinstance(value, str):
        raise ValueError(f"{op}: {what} must be text, got {value!r}")
    text = value.strip()
    if not text or len(text) > MAX_LABEL or not text.isprintable():
        raise ValueError(
            f"{op}: {what} must be 1 to {MAX_LABEL} printable characters, got {value!r}"
        )
    return text


def check_person(by: object) -> str:
    """The name or id of the person releasing the stop, stripped; ``ValueError`` unless it is
    1 to ``MAX_LABEL`` printable characters."""
    try:
        return _check_label(by, "the name or id of the person releasing it", "release")
    except ValueError as error:
        raise ValueError(f"{error} (only a person releases the stop)") from None


class EStopLatch:
    """The emergency stop's state (see the module doc). Starts released, not watching."""

    def __init__(self, params: EStopParams | None = None) -> None:
        self.params = EStopParams() if params is None else params
        self._lock = threading.Lock()
        self._state = EStopState.RELEASED
        self._source: str | None = None
        self._since: float | None = None
        self._released_by: str | None = None
        self._released_at: float | None = None
        self._beat: float | None = None
        self._engagements = 0
        self._listeners: list[Listener] = []

    # -- what it is ----------------------------------------------------------------------

    @property
    def state(self) -> EStopState:
        """Engaged or released."""
        return self._state

    @property
    def engaged(self) -> bool:
        """Whether the stop holds the arms."""
        return self._state is EStopState.ENGAGED

    @property
    def engagements(self) -> int:
        """How many times the stop engaged so far: a loop that polls sees from it an
        engagement it missed (engaged and released between two looks)."""
        return self._engagements

    @property
    def watching(self) -> bool:
        """Whether a heartbeat was seen and the latch engages when it is lost."""
        return self._beat is not None

    def snapshot(self) -> dict[str, Any]:
        """The state as a JSON-able object: ``state``, ``engaged``, ``source`` and ``since``
        (the engagement holding, if any), ``released_by`` and ``released_at`` (the last
        release), ``engagements``, ``watching``."""
        with self._lock:
            return {
                "state": self._state.value,
                "engaged": self._state is EStopState.ENGAGED,
                "source": self._source,
                "since": self._since,
                "released_by": self._released_by,
                "released_at": self._released_at,
                "engagements": self._engagements,
                "watching": self._beat is not None,
            }

    def subscribe(self, listener: Listener) -> Callable[[], None]:
        """Call ``listener`` with every transition that changes the state (from the thread
        that made it, after the lock is let go); returns a function that stops it."""
        with self._lock:
            self._listeners.append(listener)

        def unsubscribe() -> None:
            with self._lock:
                if listener in self._listeners:
                    self._listeners.remove(listener)

        return unsubscribe

    # -- what may happen to it -----------------------------------------------------------

    def engage(self, t: float, source: str) -> EStopTransition:
        """Engage the stop at ``t``, naming what engaged it (``button``, ``key``, ``topic``,
        ``signal``, ``heartbeat``, ...). Engaged already: nothing changes (the first source
        stays). ``ValueError`` for a non-finite time or a source that is not 1 to
        ``MAX_LABEL`` printable characters, and nothing changes."""
        t = _check_time(t, "engage")
        source = _check_label(source, "the source", "engage")
        with self._lock:
            transition = self._engage(t, source, "engage", f"engaged by the {source}")
        self._tell(transition)
        return transition

    def _engage(self, t: float, source: str, op: str, reason: str) -> EStopTransition:
        if self._state is EStopState.ENGAGED:
            return self._transition(
                op, False, t, None, f"already engaged by the {self._source} at t={self._since}"
            )
        self._state = EStopState.ENGAGED
        self._source, self._since = source, t
        self._engagements += 1
        return self._transition(op, True, t, None, reason)

    def release(self, t: float, by: str) -> EStopTransition:
        """Release the stop at ``t`` by the person ``by`` (a name or id). Released already:
        nothing changes. ``ValueError`` without a person (empty, not text, not printable)
        or for a non-finite time, and nothing changes.

        The heartbeat's watch goes on: released while the executive's heartbeat is still
        lost, the next :meth:`check` engages the stop again."""
        t = _check_time(t, "release")
        person = check_person(by)
        with self._lock:
            if self._state is EStopState.RELEASED:
                transition = self._transition("release", False, t, None, "not engaged")
            else:
                why = f"released by {person} (engaged by the {self._source})"
                self._state = EStopState.RELEASED
                self._source = self._since = None
                self._released_by, self._released_at = person, t
                transition = self._transition("release", True, t, person, why)
        self._tell(transition)
        return transition

    def heartbeat(self, t: float) -> EStopTransition:
        """The executive's heartbeat arrived at ``t``: from now on, losing it engages the stop.
        Changes no state; ``ValueError`` for a non-finite time."""
        t = _check_time(t, "heartbeat")
        with self._lock:
            self._beat = t if self._beat is None else max(self._beat, t)
            return self._transition("heartbeat", False, t, None, "heartbeat")

    def unwatch(self) -> None:
        """Stop watching the heartbeat until the next one (the executive ended on purpose)."""
        with self._lock:
            self._beat = None

    def check(self, t: float) -> EStopTransition:
        """Engage the stop (source ``heartbeat``) if the newest heartbeat is older than the
        timeout at ``t``; without a heartbeat seen (or after :meth:`unwatch`) nothing is
        watched. ``ValueError`` for a non-finite time."""
        t = _check_time(t, "check")
        with self._lock:
            if self._beat is None:
                transition = self._transition("check", False, t, None, "no heartbeat to watch")
            else:
                age = t - self._beat
                timeout = self.params.heartbeat_timeout
                if age <= timeout:
                    transition = self._transition(
                        "check", False, t, None, f"heartbeat {age:.3f} s old"
                    )
                else:
                    transition = self._engage(
                        t,
                        "heartbeat",
                        "check",
                        f"the executive's heartbeat is {age:.3f} s old, over {timeout:g} s",
                    )
        self._tell(transition)
        return transition

    # -- internals -----------------------------------------------------------------------

    def _transition(
        self, op: str, changed: bool, t: float, by: str | None, reason: str
    ) -> EStopTransition:
        return EStopTransition(op, self._state, changed, t, self._source, by, reason)

    def _tell(self, transition: EStopTransition) -> None:
        if not transition.changed:
            return
        with self._lock:
            listeners = list(self._listeners)
        for listener in listeners:  # every one is told, whatever one of them does
            try:
                listener(transition)
            except Exception:
                log.exception("an emergency stop listener failed on %s", transition.op)


@dataclass(frozen=True, slots=True)
class StopReport:
    """What :func:`stop_all` did: the arms stopped and, per arm that raised, the error."""

    stopped: tuple[str, ...]
    failed: Mapping[str, str] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Whether every arm took the stop."""
        return not self.failed


def stop_all(arms: Mapping[str, ArmController]) -> StopReport:
    """Call ``stop()`` on every arm, in order, going on past any that raises; which stopped
    and which failed (with the error's text)."""
    stopped: list[str] = []
    failed: dict[str, str] = {}
    for name, arm in arms.items():
        try:
            arm.stop()
        except Exception as error:  # one broken arm must not keep the others moving
            failed[name] = f"{type(error).__name__}: {error}"
        else:
            stopped.append(name)
    return StopReport(tuple(stopped), failed)


@dataclass(frozen=True, slots=True)
class HoldChange:
    """What :meth:`ArmHold.apply` did: ``stopped`` (with the :func:`stop_all` report and the
    source that engaged it) or ``released`` (with who released it)."""

    kind: str
    source: str | None = None
    by: str | None = None
    report: StopReport | None = None


class ArmHold:
    """An arm owner's loop obeying a latch: :meth:`apply` before every physics step.

    On an engagement not yet applied (even one released again since), every arm is stopped
    (:func:`stop_all`) and the hold each took is kept; while the latch stays engaged, an arm
    whose ``command`` (a :class:`~cobench.robot.command_state.CommandState`, as simulated and
    remote arms have) differs from its hold gets the hold back, so a command sent meanwhile
    never plays. Once released, the arms are the owner's to command again.
    """

    def __init__(self, latch: EStopLatch, arms: Mapping[str, ArmController]) -> None:
        self.latch = latch
        self.arms = dict(arms)
        self._applied = latch.engagements
        self._holds: dict[str, dict[str, Any]] | None = None

    @property
    def holding(self) -> bool:
        """Whether the arms are held (an engagement applied and not yet released)."""
        return self._holds is not None

    def apply(self) -> tuple[HoldChange, ...]:
        """Obey the latch now; what changed (nothing, a stop, a release, or both when the
        stop was engaged and released since the last call)."""
        latch = self.latch
        changes: list[HoldChange] = []
        engagements = latch.engagements
        if engagements != self._applied:
            self._applied = engagements
            report = stop_all(self.arms)
            self._holds = {
                name: command.to_dict()
                for name, arm in self.arms.items()
                if isinstance(command := getattr(arm, "command", None), CommandState)
            }
            changes.append(HoldChange("stopped", source=latch.snapshot()["source"], report=report))
        if self._holds is None:
            return tuple(changes)
        if latch.engaged:
            self._restore(self._holds)
        else:
            self._holds = None
            changes.append(HoldChange("released", by=latch.snapshot()["released_by"]))
        return tuple(changes)

    def _restore(self, holds: Mapping[str, dict[str, Any]]) -> None:
        for name, hold in holds.items():
            arm = self.arms[name]
            command = getattr(arm, "command", None)
            if not isinstance(command, CommandState) or command.to_dict() != hold:
                arm.command = CommandState.from_dict(hold)  # type: ignore[attr-defined]
