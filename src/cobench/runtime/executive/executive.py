"""The cooperative executive of one robot agent (paper §III-B, DESIGN.md §1 data flow).

Each control tick it reads what the robot senses (the other agents' social force, how fresh
the hand stream is, how close the hand is to each arm), asks the planner for a decision at
the decision rate, and carries it out: claims and releases roles at the task tree manager
(one role at a time), starts skills on the arm that runs them, aborts, halts and resumes,
confirms each finished skill's goal by the world predicates before completing it, and in
instructor mode plays staged demonstrations round after round until the trigger fires.

Two guards sit below the planner and override it:

- a speed-and-separation monitor per arm stops the arm when the hand is closer than the
  protective distance for the current speeds (:mod:`cobench.planning.separation`);
- a stale hand stream (no sample for ``stale_after``) pauses a peer robot, whose decisions
  are only as good as the hand's force.

The executive has no clock and no simulator: time and senses come in with each tick, the
arms are ``ArmController``s, the task tree anything with the ``TaskTree`` methods (the local
tree or a ``TaskTreeClient``). Everything it does is returned as events.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol

import numpy as np

from cobench.planning import (
    Action,
    Decision,
    ForceFn,
    Mode,
    Observation,
    RolePlanner,
    read_task_view,
)
from cobench.planning.separation import SeparationMonitor, SeparationParams
from cobench.robot.controller import ArmController
from cobench.runtime.executive.plans import BasePose, NodePlan, keyframe_positions
from cobench.skills.executor import ExecutionState, SkillExecutor, Solver, staged_demonstration
from cobench.skills.features import World, state_reference
from cobench.skills.model import Skill, SkillError, SkillState, stage_count
from cobench.tasks import Status, TaskTreeError

Event = dict[str, Any]
"""``{"t", "agent", "type", "node", ...}``: one thing the executive did or saw."""

GoalCheck = Callable[[str], "bool | None"]
"""``node -> True`` (its goal holds in the world), ``False`` (it does not) or ``None`` (no
predicate for it: trust the skill)."""

DecisionHook = Callable[[Observation, Decision], None]
"""Called with each decision and the observation it was made from, before it is acted on
(a recorder publishes both, so a replay can make the decision again)."""


class TaskTreePort(Protocol):
    """What the executive needs of a task tree: ``TaskTree`` and ``TaskTreeClient`` both."""

    def claim(self, node: str, agent: str) -> object: ...
    def release(self, node: str, agent: str) -> object: ...
    def start(self, node: str, agent: str) -> object: ...
    def complete(self, node: str, agent: str) -> object: ...
    def fail(self, node: str, agent: str) -> object: ...
    def snapshot(self) -> dict[str, Any]: ...


class ExecutiveView(Protocol):
    """What the rest of an episode sees of a robot's executive, wherever it runs: this
    process's :class:`CooperativeExecutive`, or a proxy of one in another process
    (``cobench.runtime.distributed.RemoteExecutive``)."""

    @property
    def events(self) -> list[Event]:
        """Everything done or seen, oldest first."""
        ...

    @property
    def executing(self) -> str | None:
        """The skill node being executed for the task, if any."""
        ...

    @property
    def done_order(self) -> list[str]:
        """Skill nodes completed by executing them, in order."""
        ...

    def job(self, arm: str) -> tuple[Work, str | None] | None:
        """What ``arm`` is doing: (work, node), or ``None`` when idle."""
        ...

    def tick(self, senses: Senses) -> list[Event]:
        """One control cycle; the events it produced."""
        ...


@dataclass(frozen=True, slots=True)
class ArmReading:
    """What the robot senses about one arm: hand-to-arm distance (m) and arm speed (m/s)."""

    separation: float
    speed: float


@dataclass(frozen=True, slots=True)
class Senses:
    """One tick's inputs.

    Attributes:
        t: time (s).
        force: the other agents' combined social force (points (N, 2) -> (N,)).
        hand_age: seconds since the newest hand sample (``inf`` if none yet).
        hand_speed: the hand's speed (m/s), for the separation monitor.
        arms: per arm, the separation and speed; an arm not listed this tick keeps the
            separation monitor's last verdict (no reading is no news, not good news).
    """

    t: float
    force: ForceFn
    hand_age: float = 0.0
    hand_speed: float = 0.0
    arms: Mapping[str, ArmReading] = field(default_factory=dict)


def _positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ValueError(f"ExecutiveParams.{name} must be a number > 0, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"ExecutiveParams.{name} must be finite, got {value!r}")
    return float(value)


@dataclass(frozen=True, slots=True)
class ExecutiveParams:
    """Rates, guards and pacing of the executive.

    Attributes:
        decision_period: seconds between planner decisions (20 Hz by default).
        stale_after: a hand stream silent this long (s) counts as stale (peer pause).
        pause_when_stale: whether a stale hand stream pauses the robot (peer mode).
        separation: the speed-and-separation monitor's parameters.
        resume_speed: the arm speed (m/s) assumed when deciding whether a stopped arm may
            move again.
        round_pause: instructor: seconds between one demonstration round and the next.
        turn_pause: instructor: seconds the arm waits at rest after showing the whole skill,
            for the student to take it up, before showing it again.
        approach_lift: instructor: a demonstration that starts from rest first goes this far
            (m) above its first keyframe, so it comes down onto it rather than sweeping
            through the objects next to it.
        retreat_clearance: an arm going back to rest (after yielding, after a lesson) moves
            only while the hand is at least this far (m) from it: beyond the conflict
            distance, so yielding never brings an arm close to the person it yielded to.
        speed: fraction of the joint speed limits skills play at.
        max_failures: a skill node that fails this often in a row is given up: its role is
            released and not claimed again for ``give_up_pause`` seconds.
        give_up_pause: see ``max_failures``.
    """

    decision_period: float = 0.05
    stale_after: float = 0.2
    pause_when_stale: bool = True
    separation: SeparationParams = field(default_factory=SeparationParams)
    resume_speed: float = 0.25
    round_pause: float = 1.0
    turn_pause: float = 3.0
    approach_lift: float = 0.08
    retreat_clearance: float = 0.12
    speed: float = 1.0
    max_failures: int = 2
    give_up_pause: float = 5.0

    def __post_init__(self) -> None:
        for name in (
            "decision_period",
            "stale_after",
            "resume_speed",
            "round_pause",
            "turn_pause",
            "approach_lift",
            "retreat_clearance",
            "give_up_pause",
            "speed",
        ):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        if self.speed > 1:
            raise ValueError(f"ExecutiveParams.speed must be in (0, 1], got {self.speed!r}")
        failures = self.max_failures
        if isinstance(failures, bool) or not isinstance(failures, int) or failures < 1:
            raise ValueError(
                f"ExecutiveParams.max_failures must be an int >= 1, got {self.max_failures!r}"
            )


class Work(StrEnum):
    """What an arm's execution is for."""

    TASK = "task"
    """A skill node of the task: completed in the tree when done and confirmed."""
    DEMO = "demo"
    """An instructor's staged demonstration round."""
    RETREAT = "retreat"
    """Back to the rest pose, out of the way."""
    APPROACH = "approach"
    """From rest to above a demonstration's first keyframe, so it is reached from above."""


@dataclass(slots=True)
class _Job:
    work: Work
    node: str | None
    executor: SkillExecutor
    round: int = 0


class CooperativeExecutive:
    """Runs one robot agent: planner decisions carried out on the arms and the task tree.

    Args:
        agent: this robot's agent id.
        planner: the role planner (its mode decides the behaviour).
        tree: the task tree (manager client or local tree).
        plans: per skill node, the skill and the arm (:func:`plan_nodes`).
        controllers: arm name -> controller.
        world: where objects are (object-relative keyframes, keyframe positions).
        solvers: arm name -> IK solver for object-relative keyframes.
        base_pose: arm name -> world pose of its base (keyframe positions of joint keyframes).
        rest: arm name -> a joint-space skill that takes the arm to its rest pose.
        confirm: the world check of a skill node's goal (``None``: trust every skill).
        order: instructor: skill node ids in teaching order (``None``: tree order).
        params: rates and guards.
        seed: the planner's tie-breaking seed.
        on_decision: called with every observation and the decision made from it, before
            the decision is carried out (``None``: nothing is called; also settable later as
            the ``on_decision`` attribute).
    """

    def __init__(
        self,
        agent: str,
        planner: RolePlanner,
        tree: TaskTreePort,
        plans: Mapping[str, NodePlan],
        controllers: Mapping[str, ArmController],
        world: World,
        solvers: Mapping[str, Solver],
        base_pose: BasePose,
        rest: Mapping[str, Skill],
        *,
        confirm: GoalCheck | None = None,
        order: Sequence[str] | None = None,
        params: ExecutiveParams | None = None,
        seed: int = 0,
        on_decision: DecisionHook | None = None,
    ) -> None:
        self.agent = agent
        self.planner = planner
        self.tree = tree
        self.plans = dict(plans)
        self.controllers = dict(controllers)
        self.world = world
        self.base_pose = base_pose
        self.rest = dict(rest)
        self.confirm = confirm
        self.order = None if order is None else tuple(order)
        self.params = ExecutiveParams() if params is None else params
        self.seed = int(seed)
        self.on_decision = on_decision
        unknown = sorted({plan.arm for plan in self.plans.values()} - set(self.controllers))
        if unknown:
            raise ValueError(
                f"the task's skills need arms {unknown}, but no controller drives them"
            )
        self._executors = {
            arm: SkillExecutor(
                controller,
                arm=arm,
                world=world,
                solve=solvers.get(arm),
                speed=self.params.speed,
            )
            for arm, controller in self.controllers.items()
        }
        self._monitors = {
            arm: SeparationMonitor(self.params.separation) for arm in self.controllers
        }
        self._jobs: dict[str, _Job] = {}
        self._holds: dict[str, set[str]] = {arm: set() for arm in self.controllers}
        self._stopped: set[str] = set()
        self._at_rest: set[str] = set(self.controllers)
        self._halted = False
        self._stale = False
        self._next_decision = -math.inf
        self._next_round: dict[str, float] = {}
        self._rounds: dict[str, int] = {}
        self._failures: dict[str, int] = {}
        self._cooling: dict[str, float] = {}
        self._last_refusal: tuple[str, str, str] | None = None
        self._t = -math.inf
        self.events: list[Event] = []
        """Everything done or seen, oldest first."""
        self.decision: Decision | None = None
        """The latest decision."""
        self.decisions = 0
        """How many decisions were made."""
        self.done_order: list[str] = []
        """Skill nodes this robot completed by executing them, in order."""

    # -- what is going on ---------------------------------------------------------------

    @property
    def busy_arms(self) -> tuple[str, ...]:
        """Arms with an execution under way (task, demonstration or retreat)."""
        return tuple(arm for arm, job in self._jobs.items() if job.executor.active)

    def job(self, arm: str) -> tuple[Work, str | None] | None:
        """What ``arm`` is doing: (work, node), or ``None`` when idle."""
        job = self._jobs.get(arm)
        if job is None or not job.executor.active:
            return None
        return job.work, job.node

    @property
    def executing(self) -> str | None:
        """The skill node being executed for the task, if any."""
        for job in self._jobs.values():
            if job.work is Work.TASK and job.executor.active:
                return job.node
        return None

    # -- the tick -------------------------------------------------------------------------

    def tick(self, senses: Senses) -> list[Event]:
        """One control cycle at ``senses.t``; returns the events it produced."""
        t = float(senses.t)
        if not math.isfinite(t) or t < self._t:
            raise ValueError(
                f"tick time must be finite and not go backwards: {t!r} after {self._t!r}"
            )
        self._t = t
        start = len(self.events)
        self._guard_separation(senses)
        self._guard_stream(senses)
        self._advance(t)
        if not self._stale and t >= self._next_decision:
            self._next_decision = t + self.params.decision_period
            self._decide(senses)
        self._apply_holds(t)
        return self.events[start:]

    # -- guards ---------------------------------------------------------------------------

    def _guard_separation(self, senses: Senses) -> None:
        """The speed-and-separation monitor of every arm, and the retreat clearance: an arm
        going back to rest after yielding waits, still, until the hand is at least
        ``retreat_clearance`` away (it has no task there, so it need not move near anyone).
        An arm without a reading this tick keeps its last verdict; an arm never read is not
        monitored (a setup without a separation sensor)."""
        for arm, monitor in self._monitors.items():
            reading = senses.arms.get(arm)
            if reading is None:
                continue
            holds = self._holds[arm]
            # an idle or slow arm is judged at the speed it may set off at, so it never
            # starts moving with a hand just beyond the bare margin
            speed = max(reading.speed, self.params.resume_speed)
            verdict = monitor.update(senses.t, reading.separation, senses.hand_speed, speed)
            if verdict.stop:
                holds.add("separation")
                if arm not in self._stopped and self._is_active(arm):
                    self._stopped.add(arm)
                    self._event(
                        "protective_stop",
                        self._job_node(arm),
                        arm=arm,
                        separation=round(verdict.separation, 4),
                        required=round(verdict.required, 4),
                    )
            else:
                holds.discard("separation")
                if arm in self._stopped:
                    self._stopped.discard(arm)
                    self._event("protective_resume", self._job_node(arm), arm=arm)
            job = self._jobs.get(arm)
            retreating = job is not None and job.work is Work.RETREAT
            if retreating and reading.separation < self.params.retreat_clearance:
                holds.add("clearance")
            else:
                holds.discard("clearance")

    def _guard_stream(self, senses: Senses) -> None:
        if not (self.params.pause_when_stale and self.planner.mode is Mode.PEER):
            return
        stale = not senses.hand_age <= self.params.stale_after  # NaN: stale
        if stale and not self._stale:
            age = senses.hand_age if math.isfinite(senses.hand_age) else None
            self._event("stale", self.executing, hand_age=None if age is None else round(age, 3))
        elif self._stale and not stale:
            self._event("fresh", self.executing)
        self._stale = stale
        for holds in self._holds.values():
            (holds.add if stale else holds.discard)("stale")

    def _apply_holds(self, t: float) -> None:
        for arm, job in self._jobs.items():
            executor = job.executor
            held = bool(self._holds[arm]) or (self._halted and job.work is Work.TASK)
            if held and executor.state is ExecutionState.RUNNING:
                executor.pause(t)
            elif not held and executor.state is ExecutionState.PAUSED:
                executor.resume(t)

    # -- executions -----------------------------------------------------------------------

    def _is_active(self, arm: str) -> bool:
        job = self._jobs.get(arm)
        return job is not None and job.executor.active

    def _job_node(self, arm: str) -> str | None:
        job = self._jobs.get(arm)
        return None if job is None else job.node

    def _advance(self, t: float) -> None:
        for arm, job in list(self._jobs.items()):
            executor = job.executor
            if not executor.active:
                continue
            try:
                state = executor.update(t)
            except Exception as error:  # the controller broke: stop it, end the job once
                self._event("fail", job.node, arm=arm, reason=f"the controller raised: {error}")
                self._drop_broken(arm, t)
                self._finish_failed(job, str(error))
                continue
            if state is ExecutionState.DONE:
                self._finished(arm, job, t)
            elif state is ExecutionState.FAILED:
                self._event("fail", job.node, arm=arm, reason=executor.reason)
                self._finish_failed(job, executor.reason)

    def _drop_broken(self, arm: str, t: float) -> None:
        """After ``arm``'s controller raised: try to stop it, and give the arm a fresh
        executor so the broken execution never counts as running again."""
        try:
            self.controllers[arm].stop()
        except Exception as error:
            self._event("stop_failed", self._job_node(arm), arm=arm, reason=str(error))
        old = self._executors[arm]
        self._executors[arm] = SkillExecutor(
            self.controllers[arm], arm=arm, world=old.world, solve=old.solve, speed=old.speed
        )
        del self._jobs[arm]
        self._at_rest.discard(arm)

    def _finished(self, arm: str, job: _Job, t: float) -> None:
        if job.work is Work.RETREAT:
            self._event("rested", job.node, arm=arm)
            self._at_rest.add(arm)
            if job.node in self._rounds:
                self._next_round[job.node] = t + self.params.turn_pause
            return
        if job.work is Work.APPROACH:
            self._event("approached", job.node, arm=arm)
            return
        if job.work is Work.DEMO:
            assert job.node is not None
            self._event("stage_done", job.node, arm=arm, round=job.round)
            self._next_round[job.node] = t + self.params.round_pause
            if job.round >= stage_count(self.plans[job.node].skill):
                self._retreat(arm, job.node, t)  # the whole skill shown: the student's turn
            return
        assert job.node is not None
        verdict = None if self.confirm is None else self.confirm(job.node)
        if verdict is False:
            self._event("goal_unconfirmed", job.node, arm=arm)
            self._finish_failed(job, "its goal does not hold in the world")
            return
        if self._request("complete", job.node):
            self._failures.pop(job.node, None)
            self.done_order.append(job.node)
            self._event("skill_done", job.node, arm=arm, goal_confirmed=verdict)

    def _finish_failed(self, job: _Job, reason: str) -> None:
        if job.work in (Work.DEMO, Work.APPROACH) and job.node is not None:
            self._next_round[job.node] = self._t + self.params.round_pause  # not at once
        if job.work is not Work.TASK or job.node is None:
            return
        self._request("fail", job.node, reason=reason)
        count = self._failures.get(job.node, 0) + 1
        self._failures[job.node] = count
        if count >= self.params.max_failures:
            role = self.plans[job.node].role
            self._event("give_up", job.node, failures=count)
            self._failures.pop(job.node, None)
            self._cooling[role] = self._t + self.params.give_up_pause
            self._request("release", role)

    def _start(
        self,
        arm: str,
        work: Work,
        node: str | None,
        skill: Skill,
        t: float,
        keyframes: Sequence[str] | None = None,
        round_: int = 0,
    ) -> bool:
        current = self._jobs.get(arm)
        if current is not None and current.executor.active:
            current.executor.abort(t)
        executor = self._executors[arm]
        try:
            executor.start(skill, t, keyframes)
        except (SkillError, KeyError) as error:
            self._event("fail", node, arm=arm, reason=str(error))
            return False
        self._jobs[arm] = _Job(work, node, executor, round_)
        self._at_rest.discard(arm)
        return True

    def _retreat(self, arm: str, node: str | None, t: float) -> None:
        rest = self.rest.get(arm)
        if rest is not None:
            self._start(arm, Work.RETREAT, node, rest, t)

    # -- decisions ------------------------------------------------------------------------

    def observe(self, senses: Senses, snapshot: Mapping[str, Any]) -> Observation:
        """The planner's observation now: the snapshot, the force, keyframe positions of
        every unfinished skill node (table plane), what this robot holds and executes."""
        view = read_task_view(snapshot)
        held = next((r.id for r in view.roles if not r.done and self.agent in r.owners), None)
        executing = self.executing
        keyframes = {}
        for node, leaf in view.leaves.items():
            plan = None if leaf.status is Status.DONE else self.plans.get(node)
            if plan is not None:
                points = keyframe_positions(plan, self.world, self.base_pose)
                keyframes[node] = points[:, :2]
        return Observation(
            t=senses.t,
            agent=self.agent,
            snapshot=snapshot,
            force=senses.force,
            keyframes=keyframes,
            role=held,
            executing=executing is not None and held is not None,
            halted=self._halted and held is not None,
            preferred_order=self.order,
            seed=self.seed,
        )

    def _decide(self, senses: Senses) -> None:
        snapshot = self.tree.snapshot()
        if snapshot["root"]["status"] == Status.DONE.value:
            return
        observation = self.observe(senses, snapshot)
        decision = self.planner.decide(observation)
        self.decision = decision
        self.decisions += 1
        if self.on_decision is not None:
            self.on_decision(observation, decision)
        self._act(decision, observation, senses.t)

    def _act(self, decision: Decision, observation: Observation, t: float) -> None:
        held = observation.role
        action = decision.action
        if action in (Action.CLAIM, Action.ABORT) and decision.skill is None:
            assert decision.role is not None
            if t < self._cooling.get(decision.role, -math.inf):
                return  # gave this role up a moment ago: let someone else try it first
        if action is Action.CLAIM and decision.skill is None:
            assert decision.role is not None
            self._request("claim", decision.role, reason=decision.reason)
        elif action is Action.CLAIM:
            assert decision.skill is not None
            self._start_task(decision.skill, decision.reason, t)
        elif action is Action.ABORT:
            assert decision.role is not None
            self._switch(held, decision.role, decision.reason, t)
        elif action is Action.HALT and not self._halted:
            self._halted = True
            self._event("halt", self.executing or held, reason=decision.reason)
        elif action is Action.RESUME:
            self._halted = False
            self._event("resume", self.executing or held, reason=decision.reason)
        elif action is Action.TEACH:
            assert decision.role is not None
            assert decision.skill is not None
            self._teach(observation, decision.role, decision.skill, decision.reason, t)
        elif action is Action.COMPLETE:
            assert decision.role is not None
            assert decision.skill is not None
            self._taken_up(observation, decision, t)

    def _start_task(self, node: str, reason: str, t: float) -> None:
        plan = self.plans[node]
        if not self._request("start", node, reason=reason):
            return
        if self._start(plan.arm, Work.TASK, node, plan.skill, t):
            self._event("skill_start", node, arm=plan.arm, skill=plan.skill.name)
        else:
            self._finish_failed(_Job(Work.TASK, node, self._executors[plan.arm]), "cannot start")

    def _switch(self, held: str | None, role: str, reason: str, t: float) -> None:
        if held is not None:
            for arm, job in self._jobs.items():
                if job.work is Work.TASK and job.executor.active:
                    job.executor.abort(t)
                    self._event("abort", job.node, arm=arm, reason=reason)
                    self._retreat(arm, job.node, t)
            self._halted = False
            self._request("release", held, reason=reason)
        self._request("claim", role, reason=reason)

    def _hold_role(self, held: str | None, role: str, t: float) -> bool:
        """Make ``role`` the one held (releasing another first); False if refused."""
        if held == role:
            return True
        if held is not None:
            for arm, job in self._jobs.items():
                if job.executor.active and job.work is not Work.RETREAT:
                    job.executor.abort(t)
                    self._retreat(arm, job.node, t)
            self._request("release", held)
        return self._request("claim", role)

    def _lesson_status(self, observation: Observation, role: str, node: str) -> Status:
        """The lesson's status once ``role`` is held: claimed if the role was just claimed
        (a claim marks its unfinished nodes claimed), else as observed."""
        if observation.role != role:
            return Status.CLAIMED
        return observation.tree.status[node]

    def _teach(self, observation: Observation, role: str, node: str, reason: str, t: float) -> None:
        if not self._hold_role(observation.role, role, t):
            return
        plan = self.plans[node]
        if self._lesson_status(observation, role, node) in (Status.CLAIMED, Status.FAILED):
            if not self._request("start", node, reason=reason):
                return
            self._event("lesson", node, arm=plan.arm, skill=plan.skill.name)
        if self._is_active(plan.arm) or t < self._next_round.get(node, -math.inf):
            return
        for arm in self.busy_arms:  # the other arm still on its way back: let it finish
            if arm != plan.arm:
                return
        round_ = self._rounds.get(node, 0) + 1
        sequence = staged_demonstration(plan.skill, round_)
        if not sequence:
            return
        if plan.arm in self._at_rest:
            above = approach_skill(plan.skill, self.params.approach_lift)
            if above is not None and self._start(plan.arm, Work.APPROACH, node, above, t):
                return
        if self._start(plan.arm, Work.DEMO, node, plan.skill, t, sequence, round_):
            self._rounds[node] = round_
            self._event("stage", node, arm=plan.arm, round=round_, keyframes=list(sequence))

    def _taken_up(self, observation: Observation, decision: Decision, t: float) -> None:
        node, role = decision.skill, decision.role
        assert node is not None
        assert role is not None
        if not self._hold_role(observation.role, role, t):
            return
        plan = self.plans[node]
        score = decision.scores[role].score if role in decision.scores else 0.0
        if self._lesson_status(observation, role, node) is Status.CLAIMED:
            self._request("start", node)
        if not self._request("complete", node, reason=decision.reason):
            return
        self._event("trigger", node, force=round(score, 4), reason=decision.reason)
        self._event("complete", node, rounds=self._rounds.get(node, 0))
        job = self._jobs.get(plan.arm)
        if job is not None and job.executor.active and job.work is not Work.RETREAT:
            job.executor.abort(t)  # a round or the approach to one: the student has it now
        if not self._is_active(plan.arm) and plan.arm not in self._at_rest:
            self._retreat(plan.arm, node, t)  # out of the way of the student taking it up

    # -- the task tree ----------------------------------------------------------------------

    def _request(self, op: str, node: str, *, reason: str = "") -> bool:
        """Send ``op`` to the task tree; an event either way; True if accepted."""
        try:
            getattr(self.tree, op)(node, self.agent)
        except TaskTreeError as refused:
            refusal = (op, node, str(refused))
            if refusal != self._last_refusal:  # the same refusal again says nothing new
                self._event("refused", node, op=op, error=str(refused))
            self._last_refusal = refusal
            return False
        self._last_refusal = None
        if op in ("claim", "release"):
            self._event(op, node, reason=reason)
        return True

    def _event(self, kind: str, node: str | None, **extra: Any) -> None:
        self.events.append(
            {"t": round(self._t, 4), "agent": self.agent, "type": kind, "node": node, **extra}
        )


def approach_skill(skill: Skill, lift: float) -> Skill | None:
    """A one-keyframe skill ``lift`` m above the first keyframe of ``skill``'s path, or
    ``None`` when that keyframe is not relative to an object (joint keyframes stay as
    taught)."""
    first = skill.state(skill.path()[0])
    reference = state_reference(skill, first)
    if reference is None:
        return None
    values = dict(first.values)
    values[f"tcp_from_{reference}_z"] += lift
    state = SkillState("approach", values)
    return Skill(
        name=f"{skill.name}/approach",
        features=skill.features,
        states={state.id: state},
        initiate_states=(state.id,),
        goal_states=(state.id,),
        reference=skill.reference,
    )


def zero_force(points: np.ndarray) -> np.ndarray:
    """No social force anywhere (the random baseline's planner input)."""
    return np.zeros(len(points))
