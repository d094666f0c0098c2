"""An executive in its own process, stepped in lockstep by the simulator node.

At every control tick the simulator calls ``/executive/<agent>/tick`` with a
:class:`TickRequest`: the tick's time (the ``/clock`` it just published), the robot's senses
(hand age and speed, hand-to-arm separations), every arm's :class:`ArmState` and the world
(``world``: what the executive's ``World`` and goal checks read). The :class:`ExecutiveHost`
brings its :class:`RemoteArm`\\ s and world up to date, ticks its ``CooperativeExecutive`` and
answers with a :class:`TickReply`: the tick's events, every arm's command state after the
tick, and what each arm is doing. The simulator's :class:`RemoteExecutive` plays the commands
from the next physics step on, so the episode is the one the executive would have made in the
simulator's process, to the bit.

Faults. The simulator asks again (same ``seq``) until the executive answers, so an executive
that restarts (``kill -9`` under ``cobench launch``) just stops the world for as long: sim time
does not pass. A repeated ``seq`` gets the answer already given.

An executive with a journal (:class:`~cobench.runtime.distributed.JournalBus` on its bus)
journals every tick request before it acts on it, and every answer it acts on (the manager's
replies, the social force estimates). A new executive on the dead one's journal makes those
ticks again before it serves, each call answered from the journal, so it holds the same jobs,
roles and beliefs; its first live tick is the one the simulator is asking again. A request the
dead executive had sent but whose answer it never journaled goes out again under the same id,
and the manager answers it as before. The episode is the one the dead executive would have
made.

Without a journal, a new executive reconciles before it serves: it stops every arm on its
first tick and gives back the roles the task tree says its agent holds (failing the skill
nodes it had under way), so it starts from what the manager knows rather than from what a
dead process believed. The episode completes, but it is not the one it would have been.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import msgspec

from cobench.planning import ForceFn, read_task_view
from cobench.robot.command_state import CommandState
from cobench.runtime.bus import Bus, Reply, ServiceUnavailableError, Subscription
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.distributed.arms import ArmState, Reading, RemoteArm
from cobench.runtime.distributed.journal import JournalBus
from cobench.runtime.executive import (
    ArmReading,
    CooperativeExecutive,
    Event,
    Senses,
    TaskTreePort,
    Work,
    zero_force,
)
from cobench.tasks import Status, TaskTreeError

log = logging.getLogger(__name__)

MAX_TICK_BYTES = 256 * 1024
"""A tick request larger than this is refused."""


def tick_service(agent: str) -> str:
    """``/executive/<agent>/tick``."""
    return f"/executive/{agent}/tick"


def status_service(agent: str) -> str:
    """``/executive/<agent>/status``: answers ``{"agent", "ready", "config"}``."""
    return f"/executive/{agent}/status"


class TickRequest(msgspec.Struct, frozen=True):
    """One tick, from the simulator (see the module doc).

    Attributes:
        seq: the tick's number (a retry repeats it).
        t: simulated time (s).
        hand_age: seconds since the newest hand sample (None: no sample yet).
        hand_speed: the hand's speed (m/s).
        sample_t: the newest hand sample's stamp (None: none yet), for the force.
        readings: per arm, ``[separation, speed]`` (m, m/s).
        arms: per arm, its state.
        world: what the executive's world reads (opaque here: see ``ExecutiveHost``).
        emergency_stop: whether the simulator's emergency stop holds the arms at this tick:
            the executive then holds its executions and decides nothing, at this very tick
            (and again, the same, when a restarted executive makes it again).
    """

    seq: int
    t: float
    hand_age: float | None
    hand_speed: float
    sample_t: float | None
    readings: dict[str, tuple[float, float]]
    arms: dict[str, ArmState]
    world: dict[str, Any]
    emergency_stop: bool = False


class TickReply(msgspec.Struct, frozen=True):
    """The executive's answer.

    Attributes:
        seq: the request's.
        ok: False when the request was refused (``error`` says why; nothing was ticked).
        events: the tick's events.
        commands: per arm, its ``CommandState.to_dict()`` after the tick.
        jobs: per arm, ``[work, node]`` or None when idle.
        executing: the skill node being executed for the task, if any.
        done_order: skill nodes completed by executing them, in order (all so far).
    """

    seq: int
    ok: bool = True
    error: str = ""
    events: list[dict[str, Any]] = msgspec.field(default_factory=list)
    commands: dict[str, dict[str, Any]] = msgspec.field(default_factory=dict)
    jobs: dict[str, tuple[str, str | None] | None] = msgspec.field(default_factory=dict)
    executing: str | None = None
    done_order: list[str] = msgspec.field(default_factory=list)


class SteppedArm(Protocol):
    """What the simulator side needs of an arm it steps (``SimArmController``)."""

    command: CommandState

    def joint_positions(self) -> Any: ...
    def gripper(self) -> float: ...
    def settling(self) -> bool: ...
    def end_effector_position(self) -> Any: ...


def arm_state(arm: SteppedArm, now: float) -> ArmState:
    """The state of a stepped arm at its controller's time ``now``, as sent at each tick."""
    return ArmState(
        q=[float(v) for v in arm.joint_positions()],
        gripper=float(arm.gripper()),
        settling=bool(arm.settling()),
        tcp=[float(v) for v in arm.end_effector_position()],
        command=arm.command.to_dict(),
        now=float(now),
    )


class RemoteExecutive:
    """The simulator's side: an ``ExecutiveView`` whose ticks run in the executive node.

    Args:
        bus: the bus the executive node serves on.
        agent: the robot's agent id.
        arms: the arms the simulator steps, by name.
        world: the world of this tick, as the executive's host reads it (``world()``).
        sample_time: the newest hand sample's stamp, or None.
        arm_time: the arms' controllers' time (the simulator's, unrounded).
        timeout: seconds one call waits for an answer.
        patience: seconds a tick keeps asking (an executive restarting) before it gives up
            with ``ServiceUnavailableError``.
    """

    def __init__(
        self,
        bus: Bus,
        agent: str,
        arms: Mapping[str, SteppedArm],
        world: Callable[[], dict[str, Any]],
        sample_time: Callable[[], float | None],
        arm_time: Callable[[], float],
        *,
        timeout: float = 5.0,
        patience: float = 120.0,
    ) -> None:
        self.bus = bus
        self.agent = agent
        self.arms = dict(arms)
        self.world = world
        self.sample_time = sample_time
        self.arm_time = arm_time
        self.timeout = timeout
        self.patience = patience
        self.service = tick_service(agent)
        self.events: list[Event] = []
        self.done_order: list[str] = []
        self.executing: str | None = None
        self._jobs: dict[str, tuple[Work, str | None] | None] = {}
        self._seq = 0
        self.retries = 0
        """Tick calls that had to be asked again."""

    def job(self, arm: str) -> tuple[Work, str | None] | None:
        """What ``arm`` is doing, as of the last tick."""
        return self._jobs.get(arm)

    def tick(self, senses: Senses) -> list[Event]:
        """One tick in the executive node; its events."""
        self._seq += 1
        age = senses.hand_age
        request = TickRequest(
            seq=self._seq,
            t=senses.t,
            hand_age=age if math.isfinite(age) else None,
            hand_speed=senses.hand_speed,
            sample_t=self.sample_time(),
            readings={arm: (r.separation, r.speed) for arm, r in senses.arms.items()},
            arms={name: arm_state(arm, self.arm_time()) for name, arm in self.arms.items()},
            world=self.world(),
            emergency_stop=senses.emergency_stop,
        )
        reply = self._call(encode(request))
        if not reply.ok:
            raise RuntimeError(f"executive {self.agent} refused tick {self._seq}: {reply.error}")
        for name, command in reply.commands.items():
            self.arms[name].command = CommandState.from_dict(command)
        self._jobs = {
            arm: None if job is None else (Work(job[0]), job[1]) for arm, job in reply.jobs.items()
        }
        self.executing = reply.executing
        self.done_order = list(reply.done_order)
        self.events.extend(reply.events)
        return list(reply.events)

    def _call(self, payload: bytes) -> TickReply:
        deadline = time.monotonic() + self.patience
        while True:
            try:
                reply = decode(self.bus.call(self.service, payload, self.timeout), TickReply)
            except ServiceUnavailableError:
                if time.monotonic() >= deadline:
                    raise
                self.retries += 1
                log.warning(
                    "executive %s did not answer tick %d; asking again", self.agent, self._seq
                )
                continue
            if reply.seq in (self._seq, -1):  # -1: refused before it knew the tick
                return reply
            log.warning(
                "executive %s answered tick %d for tick %d", self.agent, reply.seq, self._seq
            )


Builder = Callable[[Mapping[str, RemoteArm], dict[str, Any]], CooperativeExecutive]
"""Builds the executive on the first tick: (its arms, the first tick's world holder)."""


class ExecutiveHost:
    """The executive node's side: serves the ticks of one ``CooperativeExecutive``.

    Args:
        bus: where to serve ``/executive/<agent>/tick`` and ``/executive/<agent>/status``.
        agent: the robot's agent id.
        arms: the arm names it drives.
        build: makes the executive from its remote arms and the world holder (a dict the host
            fills with each tick's ``world`` before the tick: the executive's ``World`` and
            goal checks read it).
        tree: the task tree the executive uses (for reconciling on the first tick).
        force: gives the force at ``(t, sample_t)``; None: no force (the random baseline).
        status: extra fields of the status answer (the configuration it runs).
        journal: the journal of this executive's ticks (the bus ``tree`` and ``force`` call
            through): a host started on a dead one's journal resumes its ticks
            (:meth:`start`). None: a new host reconciles instead.

    Nothing is served until :meth:`start` (so whatever watches the executive, such as a
    decision publisher, is attached before a resumed host makes its ticks again).
    """

    def __init__(
        self,
        bus: Bus,
        agent: str,
        arms: Sequence[str],
        build: Builder,
        tree: TaskTreePort,
        *,
        force: Callable[[float, float | None], ForceFn] | None = None,
        status: Mapping[str, Any] | None = None,
        journal: JournalBus | None = None,
    ) -> None:
        self.bus = bus
        self.journal = journal
        self.agent = agent
        self.tree = tree
        self.arms = {name: RemoteArm(name) for name in arms}
        self.world: dict[str, Any] = {}
        self.executive = build(self.arms, self.world)
        self.force = force
        self.status = dict(status or {})
        self.ticks = 0
        self.request: TickRequest | None = None
        """The tick being made (or the last one)."""
        self.first: TickRequest | None = None
        """The first tick this host was asked for (``seq`` above 1: it took over an
        episode; the ticks it resumed from its journal do not count)."""
        self.resumed = 0
        """Ticks made again from the journal when the host started."""
        self._replaying = False
        self._last: tuple[int, bytes] | None = None
        self._queue: queue.Queue[tuple[bytes, Reply] | None] = queue.Queue()
        self._worker = threading.Thread(target=self._work, name=f"executive-{agent}", daemon=True)
        self._services: list[Subscription] = []

    @property
    def replaying(self) -> bool:
        """Whether the host is making a dead executive's ticks again (:meth:`start`)."""
        return self._replaying

    def start(self) -> ExecutiveHost:
        """Resume the journal's ticks, if any, then serve; returns the host."""
        if self.journal is not None and self.journal.resumed:
            self._resume(self.journal)
        self._worker.start()
        self._services = [
            self.bus.serve(
                tick_service(self.agent), lambda payload, reply: self._queue.put((payload, reply))
            ),
            self.bus.serve(status_service(self.agent), self._on_status),
        ]
        return self

    def _resume(self, journal: JournalBus) -> None:
        """Make the journal's ticks again, in order, from its answers."""
        self._replaying = True
        try:
            for payload in journal.received(tick_service(self.agent)):
                request = decode(payload, TickRequest, max_bytes=MAX_TICK_BYTES)
                self._sync(request, self._read(request))
                if self.resumed == 0:
                    self._reconcile()  # as the journal's first executive did
                self.resumed += 1
                try:
                    self._last = (request.seq, self._tick(request))
                except Exception:  # it raised for the dead one too: answered, then asked again
                    log.exception("executive %s: tick %d raised again", self.agent, request.seq)
        finally:
            self._replaying = False
        if self._last is not None:
            log.warning(
                "executive %s: resumed %d ticks from %s, to tick %d",
                self.agent,
                self.resumed,
                journal.path,
                self._last[0],
            )

    def close(self) -> None:
        """Stop serving."""
        for service in self._services:
            service.close()
        if self._worker.is_alive():
            self._queue.put(None)
            self._worker.join(timeout=2.0)

    def _on_status(self, payload: bytes, reply: Reply) -> None:
        reply(encode({"agent": self.agent, "ready": True, "ticks": self.ticks, **self.status}))

    def _work(self) -> None:  # ticks run here, never on the bus's threads (they make calls)
        while True:
            item = self._queue.get()
            if item is None:
                return
            payload, reply = item
            try:
                answer = self.handle(payload)
            except Exception as error:  # the executive broke: say so, keep serving
                log.exception("executive %s failed on a tick", self.agent)
                answer = encode(TickReply(seq=-1, ok=False, error=f"the executive raised: {error}"))
            try:
                reply(answer)
            except Exception:
                log.exception("could not answer a tick (the simulator may be gone)")

    def handle(self, payload: bytes) -> bytes:
        """One tick request in, its reply out (both encoded)."""
        try:
            request = decode(payload, TickRequest, max_bytes=MAX_TICK_BYTES)
        except MessageError as error:
            return encode(TickReply(seq=-1, ok=False, error=f"invalid tick request: {error}"))
        if self._last is not None and self._last[0] == request.seq:
            return self._last[1]  # a retry of the tick just made: the same answer
        unknown = sorted(set(request.arms) ^ set(self.arms))
        if unknown:
            return encode(
                TickReply(
                    seq=request.seq,
                    ok=False,
                    error=f"the tick's arms {sorted(request.arms)} are not this executive's "
                    f"{sorted(self.arms)}",
                )
            )
        try:
            readings = self._read(request)  # every arm checked before any changes
        except ValueError as error:
            return encode(TickReply(seq=request.seq, ok=False, error=str(error)))
        if self.journal is not None:
            self.journal.receive(tick_service(self.agent), payload)
        self._sync(request, readings)
        if self.first is None:
            self.first = request
            if self.resumed == 0:
                self._reconcile()
        answer = self._tick(request)
        self._last = (request.seq, answer)
        return answer

    def _read(self, request: TickRequest) -> dict[str, Reading]:
        """The tick's arm states, checked (``ValueError`` naming the first bad one)."""
        return {name: self.arms[name].read(state) for name, state in request.arms.items()}

    def _sync(self, request: TickRequest, readings: Mapping[str, Reading]) -> None:
        """Bring the arms and the world to the tick's."""
        for name, reading in readings.items():
            self.arms[name].take(reading)
        self.world.clear()
        self.world.update(request.world)
        self.request = request

    def _tick(self, request: TickRequest) -> bytes:
        """Tick the executive at ``request`` (synced) and encode the reply."""
        force = zero_force if self.force is None else self.force(request.t, request.sample_t)
        senses = Senses(
            request.t,
            force,
            hand_age=math.inf if request.hand_age is None else request.hand_age,
            hand_speed=request.hand_speed,
            arms={arm: ArmReading(sep, speed) for arm, (sep, speed) in request.readings.items()},
            emergency_stop=request.emergency_stop,
        )
        events = self.executive.tick(senses)
        self.ticks += 1
        executive = self.executive
        jobs: dict[str, tuple[str, str | None] | None] = {}
        for arm in self.arms:
            job = executive.job(arm)
            jobs[arm] = None if job is None else (job[0].value, job[1])
        return encode(
            TickReply(
                seq=request.seq,
                events=events,
                commands={name: arm.command.to_dict() for name, arm in self.arms.items()},
                jobs=jobs,
                executing=executive.executing,
                done_order=list(executive.done_order),
            )
        )

    def _reconcile(self) -> None:
        """Before the first tick: arms that are still playing a command from an executive
        that is gone are stopped, and the roles the tree says this agent holds are given
        back (skill nodes under way failed first), so planning starts from the manager's
        state. A fresh episode has neither, and nothing happens."""
        for arm in self.arms.values():
            if arm.is_commanded():
                log.warning("executive %s: stopping %s, left moving", self.agent, arm.name)
                arm.stop()
        view = read_task_view(self.tree.snapshot())
        for role in view.roles:
            if role.done or self.agent not in role.owners:
                continue
            for leaf in role.leaves:
                if leaf.status is Status.ACTIVE:
                    self._settle("fail", leaf.id)
            self._settle("release", role.id)

    def _settle(self, op: str, node: str) -> None:
        try:
            getattr(self.tree, op)(node, self.agent)
        except TaskTreeError as refused:
            log.warning(
                "executive %s: could not %s %s while reconciling: %s", self.agent, op, node, refused
            )
        else:
            log.warning("executive %s: %s %s, held by a previous executive", self.agent, op, node)
