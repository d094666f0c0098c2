"""The planner node: hand samples in, one role decision out per sample (docs/design.md §5).

It keeps the human's social force from ``/hand/position`` (a ``SocialForceField``), follows the
task tree (``/task_tree/get`` once at start, then every ``/task_tree/state``), scores the skill
nodes' keyframes where the blocks are (their layout positions, or ``/workbench/state`` once it
is published) and asks a :class:`~cobench.planning.RolePlanner` for a decision after every
sample. The decision goes out on ``/planner/decision`` (``Decision.to_dict()``, whose ``t`` is
the stamp of the hand sample that caused it), and with everything it was made from (the hand
samples of the force window included) on ``/planner/observation``, so ``cobench replay`` makes
a recorded live system's decisions again, as a simulated one's.

In peer and student mode it also infers what the person means (an
:class:`~cobench.planning.intent.IntentTracker`, updated at most every 50 ms of sample time,
after a fresh sample). In peer mode the goals are the roles the agent could still take (not
done, no step of them held by another agent), each with the keyframe points of its unfinished
skill nodes; in student mode they are the steps an instructor could mean now
(:func:`~cobench.planning.intent.ready_next_steps`), each with its own keyframe points. The
evidence is the hand's motion and the person's social force on them. Each belief goes out
on ``/intent/human`` (``belief_message``, its ``agent`` the deciding agent). It is published
only, never fed to the decisions.

The node does not act: it is the decision half of a cooperative executive, for a robot (or a
test, or a benchmark) that carries decisions out elsewhere. What the agent holds comes from the
snapshot (the role it owns; ``executing`` while one of its skills is active); ``role`` makes it
behave as if holding that role while the snapshot shows it holding none. ``halted`` follows its
own HALT and RESUME decisions.

A hand stream that goes quiet (no fresh sample for ``stale_after`` s of wall time, measured
from the sample's arrival) publishes ``{"stale": true, ...}`` on ``/planner/status`` once, and
``{"stale": false, ...}`` when samples come back; no decision is made without a fresh sample.
The default ``stale_after`` (0.15 s) puts the status out within 0.2 s of the last sample,
transport included: a peer robot pauses within 200 ms of a dropout.

Samples are handled by one worker thread, newest first: when samples arrive faster than
decisions are made (a flood), the older pending ones still feed the force estimate but get no
decision of their own, so the planner never falls behind the hand.
"""

from __future__ import annotations

import logging
import math
import threading
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobench.planning import (
    Action,
    Decision,
    Mode,
    Observation,
    ObservationError,
    PlannerParams,
    RolePlanner,
    other_agents_force,
    read_task_view,
)
from cobench.planning.intent import IntentTracker, ready_next_steps
from cobench.runtime.bus import (
    Bus,
    BusClosedError,
    ServiceError,
    ServiceUnavailableError,
    Subscription,
)
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.identity import ServerVerifier, subscribe_verified
from cobench.runtime.names import check_name
from cobench.runtime.nodes.messages import HAND_TOPIC, HandPosition, decode_hand_position
from cobench.runtime.recording.observation import HandWindows, publish_decision
from cobench.runtime.recording.publisher import publish_belief
from cobench.runtime.tasktree.manager import GET, STATE
from cobench.runtime.tasktree.messages import GetRequest
from cobench.socialforce import SocialForceField, SocialForceParams

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

STATUS_TOPIC = "/planner/status"
"""Where the hand stream's staleness goes (``{"agent", "stale", "t", "age"}``)."""

WORKBENCH_TOPIC = "/workbench/state"
"""Where the workbench's state is published (``{"blocks": {name: {"position"}}}``)."""

STALE_AFTER = 0.15
"""Seconds (wall time) without a fresh hand sample before ``/planner/status`` says stale."""

HUMAN = "human"
"""The agent whose force the hand samples are."""

RESTART_AFTER = 1.0
"""A stamp this many seconds older than the newest means the clock restarted (a new
simulation): the force estimate starts over. A smaller step back is dropped."""

MOVED = 1e-3
"""A block that moved less than this (m) keeps the cached keyframe positions."""

INTENT_PERIOD = 0.05
"""Seconds of sample time between updates of the intent belief (the planner's decision period
in a simulated episode, as the intent policy updates it)."""

KeyframeFn = Callable[[Mapping[str, FloatArray]], dict[str, FloatArray]]
"""``block positions -> {skill node: (K, 2) keyframe positions}`` (the table plane)."""


class LayoutWorld:
    """Blocks where the layout puts them, or where ``/workbench/state`` last said they were."""

    def __init__(self, positions: Mapping[str, FloatArray] | None = None) -> None:
        from cobench.scene import layout

        self.positions: dict[str, FloatArray] = {
            spec.name: np.array([spec.position[0], spec.position[1], spec.half_size[2]])
            for spec in layout.BLOCKS
        }
        if positions is not None:
            self.positions.update(positions)

    def object_position(self, name: str) -> FloatArray:
        """Centre of block ``name`` (world, m); ``KeyError`` if unknown."""
        return self.positions[name]


def construction_keyframes(
    snapshot: Mapping[str, Any], library_dir: str | None = None
) -> KeyframeFn:
    """Keyframe positions of every skill node of the snapshot's task, as a function of where
    the blocks are: ``plan_nodes`` with the shipped skills (or ``library_dir``'s), then
    ``keyframe_positions`` of each node on the layout's arm bases."""
    from cobench.runtime.executive.plans import keyframe_positions, plan_nodes
    from cobench.scene import layout
    from cobench.skills.library import SkillLibrary, shipped_library

    view = read_task_view(snapshot)
    library = shipped_library() if library_dir is None else SkillLibrary(library_dir)
    skills = {leaf.skill: library.load(leaf.skill) for leaf in view.leaves.values()}
    plans = plan_nodes(view, skills)

    def keyframes(blocks: Mapping[str, FloatArray]) -> dict[str, FloatArray]:
        world = LayoutWorld(blocks)
        return {
            node: keyframe_positions(plan, world, layout.arm_base_pose)[:, :2].copy()
            for node, plan in plans.items()
        }

    return keyframes


def _no_keyframes(blocks: Mapping[str, FloatArray]) -> dict[str, FloatArray]:
    return {}


def _unfinished_leaves(node: Mapping[str, Any]) -> list[str]:
    found: list[str] = []
    stack = [node]
    while stack:
        entry = stack.pop()
        children = entry.get("children") or []
        if not children and entry.get("status") != "done":
            found.append(str(entry["id"]))
        stack.extend(children)
    return found


def _owned_active(node: Mapping[str, Any], agent: str) -> bool:
    stack = [node]
    while stack:
        entry = stack.pop()
        leaf = not entry.get("children")
        if leaf and entry.get("status") == "active" and entry.get("owner") == agent:
            return True
        stack.extend(entry.get("children") or [])
    return False


class PlannerNode:
    """Decides for ``agent`` after every hand sample; see the module doc.

    Args:
        bus: where to subscribe and publish.
        mode: student, peer or instructor.
        agent: the deciding agent (``robot``).
        role: behave as holding this role while the snapshot shows the agent holding none.
        params: the planner's thresholds.
        force_params: the social force estimator's parameters.
        seed: tie-breaking seed (see :class:`~cobench.planning.Observation`).
        preferred_order: instructor: skill node ids in teaching order.
        stale_after: seconds without a fresh sample before the stream is reported stale.
        keyframes: block positions -> keyframe positions per skill node; None: made from
            the first snapshot with the skills of ``library_dir`` (the shipped ones if None),
            see :func:`construction_keyframes`.
        library_dir: a skill library directory.
        source: the hand topic.
        clock: wall time for staleness (``time.monotonic``).
        get_retry: seconds between ``/task_tree/get`` tries until a snapshot arrives.
        manager: the manager's public key: only the task tree it signed is taken (see
            ``cobench.runtime.identity``); None: any.
    """

    def __init__(
        self,
        bus: Bus,
        mode: Mode | str = Mode.PEER,
        *,
        agent: str = "robot",
        role: str | None = None,
        params: PlannerParams | None = None,
        force_params: SocialForceParams | None = None,
        seed: int = 0,
        preferred_order: Sequence[str] | None = None,
        stale_after: float = STALE_AFTER,
        keyframes: KeyframeFn | None = None,
        library_dir: str | None = None,
        source: str = HAND_TOPIC,
        clock: Callable[[], float] = time.monotonic,
        get_retry: float = 0.5,
        manager: ServerVerifier | None = None,
    ) -> None:
        if not (math.isfinite(stale_after) and stale_after > 0):
            raise ValueError(
                f"stale_after must be a finite number of seconds > 0, got {stale_after!r}"
            )
        if not isinstance(agent, str) or not agent.strip() or agent == HUMAN:
            raise ValueError(f"agent must be a non-empty id other than {HUMAN!r}, got {agent!r}")
        self.bus = bus
        self.planner = RolePlanner(mode, params)
        self.agent = agent
        self.role = role
        self.seed = seed
        self.preferred_order = None if preferred_order is None else tuple(preferred_order)
        self.stale_after = float(stale_after)
        self.source = check_name(source)
        self.field = SocialForceField(force_params or SocialForceParams())
        self.windows = HandWindows(self.field.params)
        """The samples of the force window, for each decision's ``/planner/observation``."""
        self._keyframe_fn = keyframes
        self._auto_keyframes = keyframes is None
        self.library_dir = library_dir
        self._clock = clock
        self._get_retry = get_retry
        self.manager = manager
        self._cond = threading.Condition()
        self._snapshot: dict[str, Any] | None = None
        self._blocks: dict[str, FloatArray] = {}
        self._keyframes: dict[str, FloatArray] | None = None
        self._pending: list[HandPosition] = []
        self._last_fresh: float | None = None
        self._last_t: float | None = None
        self._started_at = clock()
        self._stale: bool | None = None
        self._halted = False
        self._halted_role: str | None = None
        self._closed = False
        self._subscriptions: list[Subscription] = []
        self._threads: list[threading.Thread] = []
        self.decisions = 0
        """Decisions published so far."""
        self.skipped = 0
        """Samples that got no decision of their own (a newer one was pending)."""
        self.dropped = 0
        """Messages dropped as malformed or out of order."""
        self.last: Decision | None = None
        """The last decision published."""
        self.intent: IntentTracker | None = (
            IntentTracker(period=INTENT_PERIOD)
            if self.planner.mode in (Mode.PEER, Mode.STUDENT)
            else None
        )
        """Peer mode: the belief about which role the person heads for; student mode: which
        ready step the instructor means (``intent.belief``); ``None`` in instructor mode,
        which publishes none."""
        self.beliefs = 0
        """Beliefs published on ``/intent/human`` so far."""

    # -- lifecycle --------------------------------------------------------------------------

    def start(self) -> PlannerNode:
        """Subscribe, ask for the task tree, and start deciding."""
        if self._threads:
            raise RuntimeError("the planner node is already running")
        self._warm_up()
        self._subscriptions = [
            subscribe_verified(self.bus, STATE, self._on_state, self.manager),
            self.bus.subscribe(WORKBENCH_TOPIC, self._on_workbench),
            self.bus.subscribe(self.source, self._on_hand),
        ]
        self._started_at = self._clock()
        self._threads = [
            threading.Thread(target=self._fetch_tree, name="planner-get", daemon=True),
            threading.Thread(target=self._work, name="planner", daemon=True),
        ]
        for thread in self._threads:
            thread.start()
        return self

    def close(self) -> None:
        """Stop deciding and unsubscribe."""
        for subscription in self._subscriptions:
            subscription.close()
        self._subscriptions = []
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        for thread in self._threads:
            thread.join(timeout=5.0)
        self._threads = []

    def __enter__(self) -> PlannerNode:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def snapshot(self) -> dict[str, Any] | None:
        """The newest task tree snapshot seen, if any."""
        with self._cond:
            return self._snapshot

    @property
    def stale(self) -> bool | None:
        """Whether the hand stream was last reported stale (None: not reported yet)."""
        with self._cond:
            return self._stale

    def _warm_up(self) -> None:
        """Compile the force kernels now rather than on the first real sample."""
        field = SocialForceField(self.field.params)
        for k in range(4):
            field.add(HUMAN, 0.01 * k, [0.01 * k, 0.02 * k * k])
        field.value(np.zeros((2, 2)), now=0.03, exclude=(self.agent,))

    # -- inputs -----------------------------------------------------------------------------

    def _fetch_tree(self) -> None:
        while True:
            with self._cond:
                if self._closed or self._snapshot is not None:
                    return
            try:
                request, accept = b"{}", None
                if self.manager is not None:  # a fresh nonce: no old signed answer passes
                    request = encode(GetRequest(nonce=uuid.uuid4().hex))
                    accept = self.manager.accepts_reply(GET, request)
                wait = max(self._get_retry, 0.2)
                payload = self.bus.call(GET, request, timeout=wait, accept=accept)
            except BusClosedError:
                return
            except (ServiceUnavailableError, ServiceError) as error:  # the manager may be late
                log.debug("planner: /task_tree/get not answered yet: %s", error)
                with self._cond:
                    self._cond.wait(self._get_retry)
                continue
            try:
                reply = decode(payload)
                if not (isinstance(reply, dict) and reply.get("ok")):
                    raise MessageError(f"refused: {reply!r}")
                self._take_snapshot(reply["snapshot"])
            except (MessageError, KeyError, ObservationError) as error:
                log.warning("planner: bad /task_tree/get reply: %s", error)
                with self._cond:
                    self._cond.wait(self._get_retry)

    def _on_state(self, payload: bytes) -> None:
        try:
            snapshot = decode(payload)
            self._take_snapshot(snapshot)
        except (MessageError, ObservationError) as error:
            self.dropped += 1
            log.warning("planner: dropped a /task_tree/state message: %s", error)

    def _take_snapshot(self, snapshot: Any) -> None:
        view = read_task_view(snapshot)  # ObservationError if malformed
        with self._cond:
            if self._older(view.task, view.version):
                return  # an older state arriving late
            current = self._snapshot
            new_task = current is None or current.get("task") != view.task
        keyframe_fn = None
        if new_task and self._auto_keyframes:  # made before the snapshot counts as seen
            try:
                keyframe_fn = construction_keyframes(snapshot, self.library_dir)
            except Exception as error:
                log.error("planner: no keyframe positions for task %r: %s", view.task, error)
                keyframe_fn = _no_keyframes
        with self._cond:
            if keyframe_fn is not None:
                self._keyframe_fn = keyframe_fn
            if new_task:
                self._keyframes = None
            if not self._older(view.task, view.version):
                self._snapshot = dict(snapshot)
            self._cond.notify_all()

    def _older(self, task: str, version: int) -> bool:
        current = self._snapshot
        return (
            current is not None
            and current.get("task") == task
            and int(current["version"]) > version
        )

    def _on_workbench(self, payload: bytes) -> None:
        try:
            message = decode(payload)
            blocks = {
                str(name): np.array(entry["position"], dtype=np.float64).reshape(3)
                for name, entry in message["blocks"].items()
            }
            if not all(np.isfinite(p).all() for p in blocks.values()):
                raise ValueError("positions must be finite")
        except (MessageError, KeyError, TypeError, ValueError, AttributeError) as error:
            self.dropped += 1
            log.debug("planner: dropped a /workbench/state message: %s", error)
            return
        with self._cond:
            moved = any(
                name not in self._blocks or float(np.max(np.abs(p - self._blocks[name]))) > MOVED
                for name, p in blocks.items()
            )
            if moved:
                self._blocks.update(blocks)
                self._keyframes = None

    def _on_hand(self, payload: bytes) -> None:
        try:
            sample = decode_hand_position(payload)
        except MessageError as error:
            self.dropped += 1
            log.warning("planner: dropped a message on %s: %s", self.source, error)
            return
        arrived = self._clock()
        with self._cond:
            if not sample.stale and sample.confidence > 0:
                self._last_fresh = arrived
            elif sample.stale:
                self._last_fresh = None  # the tracker says the hand is gone
            self._pending.append(sample)
            self._cond.notify_all()

    # -- the worker -------------------------------------------------------------------------

    def _work(self) -> None:
        while True:
            status: dict[str, Any] | None = None
            stale = False
            with self._cond:
                while not self._closed and not self._pending:
                    now = self._clock()
                    deadline = self._stale_deadline()
                    if deadline is not None and now >= deadline:
                        status = self._mark_stale(True, now, self._last_t)
                        break
                    self._cond.wait(None if deadline is None else deadline - now)
                if self._closed:
                    return
                samples, self._pending = self._pending, []
                if samples:
                    now = self._clock()
                    fresh = (
                        self._last_fresh is not None and now - self._last_fresh < self.stale_after
                    )
                    if samples[-1].stale or fresh:
                        status = self._mark_stale(not fresh, now, samples[-1].t)
                    stale = self._stale is True
            if status is not None:
                self.bus.publish(STATUS_TOPIC, encode(status))
            if not samples:
                continue
            latest = self._feed(samples)
            if latest is not None and not stale:
                self._decide(latest)
                self._infer(latest)

    def _mark_stale(self, stale: bool, now: float, t: float | None) -> dict[str, Any] | None:
        """The status message if the stream's staleness changes to ``stale``, else None;
        ``t`` is the stamp of the newest sample (None before the first)."""
        if self._stale is stale:
            return None
        self._stale = stale
        age = None if self._last_fresh is None else now - self._last_fresh
        return {"agent": self.agent, "stale": stale, "t": t, "age": age}

    def _stale_deadline(self) -> float | None:
        if self._stale is True:
            return None  # reported; the next fresh sample clears it
        start = self._last_fresh if self._last_fresh is not None else self._started_at
        return start + self.stale_after

    def _feed(self, samples: list[HandPosition]) -> HandPosition | None:
        """Add fresh samples to the force estimate (worker thread only); the newest sample
        kept, which gets the decision (None if all were out of order)."""
        kept: HandPosition | None = None
        for sample in samples:
            if self._last_t is not None and sample.t < self._last_t:
                if self._last_t - sample.t < RESTART_AFTER:
                    self.dropped += 1
                    continue
                self.field = SocialForceField(self.field.params)  # the clock restarted
                self.windows = HandWindows(self.field.params)
                if self.intent is not None:
                    self.intent = IntentTracker(self.intent.params, self.intent.period)
            self._last_t = sample.t
            if not sample.stale and sample.confidence > 0:
                xy = [sample.point.x, sample.point.y]
                self.field.add(HUMAN, sample.t, xy)
                self.windows.add(HUMAN, sample.t, xy)
            if kept is not None:
                self.skipped += 1
            kept = sample
        return kept

    def _current(self) -> tuple[dict[str, Any], dict[str, FloatArray]] | None:
        """The newest snapshot and every skill node's keyframe points where the blocks are
        now (worked out again only after a block moved); None before the first snapshot."""
        with self._cond:
            snapshot = self._snapshot
            if snapshot is None or self._keyframe_fn is None:
                return None
            if self._keyframes is None:
                self._keyframes = self._keyframe_fn(dict(self._blocks))
            return snapshot, self._keyframes

    def _observation(self, sample: HandPosition) -> Observation | None:
        current = self._current()
        if current is None:
            return None
        snapshot, keyframes = current
        unfinished = set(_unfinished_leaves(snapshot["root"]))
        held = self._held(snapshot)
        if held != self._halted_role:
            self._halted, self._halted_role = False, held
        executing = held is not None and _owned_active(self._role_entry(snapshot, held), self.agent)
        return Observation(
            t=sample.t,
            agent=self.agent,
            snapshot=snapshot,
            force=other_agents_force(self.field, self.agent, now=sample.t),
            keyframes={node: points for node, points in keyframes.items() if node in unfinished},
            role=held,
            executing=executing,
            halted=self._halted and held is not None,
            preferred_order=self.preferred_order,
            seed=self.seed,
        )

    @staticmethod
    def _role_entry(snapshot: Mapping[str, Any], role: str) -> Mapping[str, Any]:
        for entry in snapshot["root"]["children"]:
            if entry["id"] == role:
                return dict(entry)
        raise KeyError(role)

    def _held(self, snapshot: Mapping[str, Any]) -> str | None:
        """The role the snapshot shows this agent owning, else ``role`` if it is free."""
        fallback = None
        for entry in snapshot["root"]["children"]:
            if entry.get("status") == "done":
                continue
            owners = _owners(entry)
            if self.agent in owners:
                return str(entry["id"])
            if entry["id"] == self.role and not owners:
                fallback = self.role
        return fallback

    def _decide(self, sample: HandPosition) -> None:
        try:
            observation = self._observation(sample)
        except ObservationError as error:
            log.warning("planner: cannot decide on this snapshot: %s", error)
            return
        if observation is None:
            return  # no task tree yet
        decision = self.planner.decide(observation)
        if decision.action is Action.HALT:
            self._halted = True
        elif decision.action is not Action.WAIT:
            self._halted = False
        force = self.windows.force_record(observation.t, exclude=(self.agent,))
        publish_decision(self.bus, observation, decision, force)
        self.decisions += 1
        self.last = decision

    def _infer(self, sample: HandPosition) -> None:
        """Peer and student mode: update the intent belief with a fresh ``sample`` when an
        update is due (at most every :data:`INTENT_PERIOD` s of sample time) and publish it."""
        tracker = self.intent
        if tracker is None or sample.stale or sample.confidence <= 0 or not tracker.due(sample.t):
            return
        current = self._current()
        if current is None:
            return  # no task tree yet: no goals
        goals = self._goals(*current)
        force = other_agents_force(self.field, self.agent, now=sample.t)
        hand = (sample.t, np.array([sample.point.x, sample.point.y]))
        try:
            belief = tracker.update(sample.t, hand, goals, force)
        except ValueError as error:  # a role named like the no-goal hypothesis
            log.warning("planner: no intent belief on this snapshot: %s", error)
            return
        if belief is not None:
            publish_belief(self.bus, sample.t, self.agent, belief)
            self.beliefs += 1

    def _goals(
        self, snapshot: Mapping[str, Any], keyframes: Mapping[str, FloatArray]
    ) -> dict[str, FloatArray]:
        """Peer: the roles this agent could still take (not done, no step of them held by
        another agent) -> the keyframe points (K, 2) of their unfinished skill nodes; student:
        the steps an instructor could mean now -> their keyframe points. A goal with no point
        is none."""
        if self.planner.mode is Mode.STUDENT:
            steps = ready_next_steps(read_task_view(snapshot), self.agent)
            return {s: keyframes[s] for s in steps if s in keyframes and len(keyframes[s])}
        goals: dict[str, FloatArray] = {}
        for entry in snapshot["root"]["children"]:
            if entry.get("status") == "done" or _owners(entry) - {self.agent}:
                continue
            points = [
                keyframes[node]
                for node in _unfinished_leaves(entry)
                if node in keyframes and len(keyframes[node])
            ]
            if points:
                goals[str(entry["id"])] = np.concatenate(points)
        return goals


def _owners(node: Mapping[str, Any]) -> set[str]:
    found: set[str] = set()
    stack = [node]
    while stack:
        entry = stack.pop()
        if entry.get("owner") is not None and entry.get("status") != "done":
            found.add(str(entry["owner"]))
        stack.extend(entry.get("children") or [])
    return found
