"""The cooperative executive of one robot agent (paper §III-B).

Each control tick it reads what the robot senses (the other agents' social force, how fresh
the hand stream is, how close the hand is to each arm), asks the planner for a decision at
the decision rate, and carries it out: claims and releases roles at the task tree manager
(one role at a time), starts skills on the arm that runs them, aborts, halts and resumes,
confirms each finished skill's goal by the world predicates before completing it, and in
instructor mode plays staged demonstrations round after round until the trigger fires.

The guards below the planner (:mod:`cobench.runtime.executive.guards`: speed and separation,
a stale hand stream, the emergency stop) override it, arm by arm.

The executive has no clock and no simulator: time and senses come in with each tick, the
arms are ``ArmController``s, the task tree anything with the ``TaskTree`` methods (the local
tree or a ``TaskTreeClient``). Everything it does is returned as events.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from cobench.planning import (
    Action,
    Decision,
    Mode,
    Observation,
    RolePlanner,
    read_task_view,
)
from cobench.robot.controller import ArmController
from cobench.runtime.executive.anchoring import AnchoredWorld
from cobench.runtime.executive.approach import approach_skill
from cobench.runtime.executive.guards import Guards
from cobench.runtime.executive.jobs import Job, Work
from cobench.runtime.executive.params import Demonstration, ExecutiveParams, Workspace
from cobench.runtime.executive.plans import BasePose, NodePlan, workspace_positions
from cobench.runtime.executive.ports import DecisionHook, Event, GoalCheck, TaskTreePort
from cobench.runtime.executive.senses import Senses
from cobench.skills.executor import ExecutionState, SkillExecutor, Solver, staged_demonstration
from cobench.skills.features import World, state_reference
from cobench.skills.model import Skill, SkillError, stage_count
from cobench.tasks import SnapshotMemo, Status, TaskTreeError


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
        confirm_lesson: instructor: the world check that the student did a lesson (``None``,
            or ``None`` from it for a node: the trigger alone completes the lesson).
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
        confirm_lesson: GoalCheck | None = None,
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
        self.confirm_lesson = confirm_lesson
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
        self._guards = Guards(self.controllers, self.params, self._event)
        self._jobs: dict[str, Job] = {}
        self._at_rest: set[str] = set(self.controllers)
        self._halted = False
        self._next_decision = -math.inf
        self._next_round: dict[str, float] = {}
        self._rounds: dict[str, int] = {}
        self._failures: dict[str, int] = {}
        self._cooling: dict[str, float] = {}
        self._watching: dict[str, float] = {}
        self._armed: set[str] = set()
        self._anchors: dict[str, World] = {}
        self._last_refusal: tuple[str, str, str] | None = None
        self._task_view = SnapshotMemo(read_task_view)
        """The task view of the last snapshot read (read again only when the tree changed)."""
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
        self._guards.watch_separation(senses, self._jobs)
        if self.params.pause_when_stale and self.planner.mode is Mode.PEER:
            self._guards.watch_stream(senses, self.executing)
        self._guards.watch_emergency(senses, self.executing)
        if self._guards.emergency:
            self._apply_holds(t)  # paused before they could set off for a next keyframe
        self._advance(t)
        guarded = self._guards.stale or self._guards.emergency
        if not guarded and t >= self._next_decision:
            self._next_decision = t + self.params.decision_period
            self._decide(senses)
        self._apply_holds(t)
        return self.events[start:]

    # -- the mode -------------------------------------------------------------------------

    def set_mode(self, mode: Mode | str, t: float, reason: str = "") -> list[Event]:
        """Run the planner in ``mode`` from ``t`` on (a robot whose mode is inferred, or told
        on the tablet); returns the events it produced, a ``mode`` event last (none when the
        mode is the one running).

        Student and peer both execute task steps, so a switch between them keeps the held
        role and the step under way, unless the peer had halted it for a crowded role: a
        student is not told to go on, so the halted step is aborted and its arm rests (a halt
        with nothing under way just ends, with a ``resume`` event). A
        switch into or out of instructor mode carries nothing over: a lesson is not the step,
        and a step under way is not a lesson. The arms stop what they were doing and go back
        to rest; a lesson the student has done (its result holds) is completed first; the
        held role is released, and the lessons' rounds start again. A robot leaving peer mode
        stops watching the hand stream (only a peer pauses on a stale one). The new mode's
        planner decides at once. ``ValueError`` (nothing changed) on an unknown mode or a
        non-finite time.
        """
        try:
            new = Mode(mode)
        except ValueError:
            raise ValueError(
                f"mode must be one of {[m.value for m in Mode]}, got {mode!r}"
            ) from None
        old = self.planner.mode
        if new is old:
            return []
        if not math.isfinite(t):
            raise ValueError(f"t must be a finite number of seconds, got {t!r}")
        self._t = t = max(float(t), self._t)  # later ticks may not go back before it
        start = len(self.events)
        why = f"now {new.value} mode"
        if old is Mode.PEER:
            self._guards.stop_watching_stream(self.executing)
        stopped = self._stop_work(t, why) if Mode.INSTRUCTOR in (old, new) or self._halted else 0
        if self._halted and not stopped:  # halted with nothing under way: the halt ends here
            self._event("resume", self._held_role(), reason=why)
        if Mode.INSTRUCTOR in (old, new):
            for node in list(self._watching):
                if self._lesson_done(node):
                    self._complete_lesson(node, why)
            held = self._held_role()
            if held is not None:
                self._request("release", held, reason=why)
            for state in (self._watching, self._next_round, self._rounds, self._anchors):
                state.clear()
            self._armed.clear()
        self._halted = False
        self.planner = RolePlanner(new, self.planner.params)
        self._next_decision = -math.inf
        self._event("mode", None, mode=new.value, previous=old.value, reason=reason)
        return self.events[start:]

    def _held_role(self) -> str | None:
        """The role this robot holds and has not finished, as the tree says now."""
        view = self._task_view(self.tree.snapshot())
        return next((r.id for r in view.roles if not r.done and self.agent in r.owners), None)

    def _stop_work(self, t: float, why: str) -> int:
        """Abort every arm's task step, lesson round or approach and send it to rest (an
        aborted task step is reported failed to the tree, so it may be started again); how
        many were aborted."""
        stopped = 0
        for arm, job in list(self._jobs.items()):
            if job.executor.active and job.work is not Work.RETREAT:
                stopped += 1
                job.executor.abort(t)
                self._event("abort", job.node, arm=arm, reason=why)
                if job.work is Work.TASK and job.node is not None:
                    self._request("fail", job.node, reason=why)
                self._retreat(arm, job.node, t)
        return stopped

    # -- holds ----------------------------------------------------------------------------

    def _apply_holds(self, t: float) -> None:
        for arm, job in self._jobs.items():
            executor = job.executor
            held = self._guards.holding(arm) or (self._halted and job.work is Work.TASK)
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
                self._drop_broken(arm)
                self._finish_failed(job, str(error))
                continue
            if state is ExecutionState.DONE:
                self._finished(arm, job, t)
            elif state is ExecutionState.FAILED:
                self._event("fail", job.node, arm=arm, reason=executor.reason)
                self._finish_failed(job, executor.reason)

    def _drop_broken(self, arm: str) -> None:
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

    def _finished(self, arm: str, job: Job, t: float) -> None:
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

    def _finish_failed(self, job: Job, reason: str) -> None:
        if job.work in (Work.DEMO, Work.APPROACH) and job.node is not None:
            self._next_round[job.node] = self._t + self.params.round_pause  # not at once
            arm = self.plans[job.node].arm
            if not self._is_active(arm):  # a round it could not play ends back at rest
                self._retreat(arm, job.node, self._t)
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
        world: World | None = None,
    ) -> bool:
        current = self._jobs.get(arm)
        if current is not None and current.executor.active:
            current.executor.abort(t)
        executor = self._executors[arm]
        executor.world = self.world if world is None else world
        try:
            executor.start(skill, t, keyframes)
        except (SkillError, KeyError) as error:
            self._event("fail", node, arm=arm, reason=str(error))
            return False
        self._jobs[arm] = Job(work, node, executor, round_)
        self._at_rest.discard(arm)
        return True

    def _retreat(self, arm: str, node: str | None, t: float) -> None:
        rest = self.rest.get(arm)
        if rest is not None:
            self._start(arm, Work.RETREAT, node, rest, t)

    # -- decisions ------------------------------------------------------------------------

    def observe(self, senses: Senses, snapshot: Mapping[str, Any]) -> Observation:
        """The planner's observation now: the snapshot, the force, where every unfinished
        skill node works (table plane; its keyframes, or its workspace as ``params.workspace``
        says, goal keyframe last), what this robot holds and executes."""
        view = self._task_view(snapshot)
        held = next((r.id for r in view.roles if not r.done and self.agent in r.owners), None)
        executing = self.executing
        params = self.params
        path_step = None if params.workspace is Workspace.KEYFRAMES else params.path_step
        object_radius = (
            params.object_radius if params.workspace is Workspace.PATH_AND_OBJECTS else None
        )
        keyframes = {}
        for node, leaf in view.leaves.items():
            plan = None if leaf.status is Status.DONE else self.plans.get(node)
            if plan is not None:
                points = workspace_positions(
                    plan,
                    self.world,
                    self.base_pose,
                    path_step=path_step,
                    object_radius=object_radius,
                )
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
            told=senses.told,
            view=view,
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
            self._armed.add(decision.skill)  # below the trigger: a rise from here counts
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
            self._finish_failed(Job(Work.TASK, node, self._executors[plan.arm]), "cannot start")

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
        if node in self._watching:
            if self._lesson_done(node):
                self._complete_lesson(node, reason)
                return
            if t - self._watching[node] < self.params.lesson_watch:
                return  # the student is at it: no demonstration in their way
            del self._watching[node]
            self._anchors.pop(node, None)  # the student may have moved things: look again
            self._event("not_taken_up", node, waited=self.params.lesson_watch)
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
        shown = self._shown(plan.skill, round_)
        sequence = staged_demonstration(plan.skill, shown)
        if not sequence:
            return
        world = self._anchor(node)
        if plan.arm in self._at_rest:
            above = approach_skill(plan.skill, self.params.approach_lift)
            if above is not None and self._start(
                plan.arm, Work.APPROACH, node, above, t, world=world
            ):
                return
        if self._start(plan.arm, Work.DEMO, node, plan.skill, t, sequence, shown, world):
            self._rounds[node] = round_
            self._event("stage", node, arm=plan.arm, round=round_, keyframes=list(sequence))

    def _shown(self, skill: Skill, round_: int) -> int:
        """How many stages round ``round_`` of a lesson shows (0: nothing), as
        ``params.demonstration`` says."""
        how = self.params.demonstration
        if how is Demonstration.NONE:
            return 0
        return stage_count(skill) if how is Demonstration.FULL else round_

    def _anchor(self, node: str) -> World:
        """The world a lesson's demonstrations follow (see ``anchor_demonstrations``)."""
        if not self.params.anchor_demonstrations:
            return self.world
        anchored = self._anchors.get(node)
        if anchored is None:
            skill = self.plans[node].skill
            names = {state_reference(skill, skill.state(sid)) for sid in skill.path()}
            anchored = AnchoredWorld(
                self.world,
                sorted(n for n in names if n is not None),
                self.params.demonstration_lift,
            )
            self._anchors[node] = anchored
        return anchored

    def _taken_up(self, observation: Observation, decision: Decision, t: float) -> None:
        node, role = decision.skill, decision.role
        assert node is not None
        assert role is not None
        if not self._hold_role(observation.role, role, t):
            return
        if node not in self._watching and node not in self._armed:
            return  # force there since the lesson began (the last lesson's hand): not a take-up
        plan = self.plans[node]
        if self._lesson_status(observation, role, node) is Status.CLAIMED:
            self._request("start", node)
        if node not in self._watching:
            score = decision.scores[role].score if role in decision.scores else 0.0
            self._event("trigger", node, force=round(score, 4), reason=decision.reason)
            self._watching[node] = t
            job = self._jobs.get(plan.arm)
            if job is not None and job.executor.active and job.work is not Work.RETREAT:
                job.executor.abort(t)  # a round or the approach to one: the student has it
            if not self._is_active(plan.arm) and plan.arm not in self._at_rest:
                self._retreat(plan.arm, node, t)  # out of the way of the student
        if self._lesson_done(node):
            self._complete_lesson(node, decision.reason)

    def _lesson_done(self, node: str) -> bool:
        """Whether the student's result holds (always, without a lesson check)."""
        verdict = None if self.confirm_lesson is None else self.confirm_lesson(node)
        return verdict is not False

    def _complete_lesson(self, node: str, reason: str) -> None:
        if self._request("complete", node, reason=reason):
            self._watching.pop(node, None)
            self._event("complete", node, rounds=self._rounds.get(node, 0))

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
