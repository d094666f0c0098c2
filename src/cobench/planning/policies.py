"""The three behaviours as pure functions ``(observation, params) -> Decision`` (docs/design.md §5).

Shared reading of the paper (§III-D, §IV-1..3):

- *Candidates* are the roles that are not done and have no unfinished node owned by another
  agent; the held role is one of them. *Unclaimed* candidates are those nobody owns.
- An agent holds one role at a time, so switching is ``ABORT`` (release, then claim the
  decision's role), never a second ``CLAIM``.
- ``CLAIM`` of a role does not wait for preconditions (claiming never does); ``CLAIM`` with a
  skill starts the held role's first unfinished skill whose preconditions are done, and if
  none is ready the planner waits.
- Every decision carries the scores of every candidate, so the record shows the comparison.
"""

from __future__ import annotations

from types import MappingProxyType

from cobench.planning.decision import Decision
from cobench.planning.modes import Action, Mode
from cobench.planning.observation import Observation
from cobench.planning.params import PlannerParams
from cobench.planning.scoring import CandidateScore, most_desirable, score_lesson, score_roles
from cobench.planning.taskview import RoleView

Scores = dict[str, CandidateScore]


def candidates(observation: Observation) -> tuple[RoleView, ...]:
    """Roles this agent may hold: not done, no unfinished node owned by another agent."""
    me = observation.agent
    return tuple(role for role in observation.tree.roles if not role.done and role.owners <= {me})


def _decision(
    observation: Observation,
    mode: Mode,
    params: PlannerParams,
    scores: Scores,
    action: Action,
    reason: str,
    role: str | None = None,
    skill: str | None = None,
) -> Decision:
    return Decision(
        action=action,
        role=role,
        skill=skill,
        scores=MappingProxyType(scores),
        reason=reason,
        t=observation.t,
        mode=mode,
        agent=observation.agent,
        params=params,
    )


def _tie_note(ties: int) -> str:
    return f" (drawn at random among {ties} tied)" if ties > 1 else ""


def _start_next(
    observation: Observation, mode: Mode, params: PlannerParams, scores: Scores, why: str
) -> Decision:
    """``CLAIM`` with the held role's first ready unfinished skill, or ``WAIT`` for its
    preconditions."""
    assert observation.role is not None
    tree = observation.tree
    role = tree.role(observation.role)
    unfinished = role.next_skills(len(role.leaves))
    for leaf in unfinished:
        if tree.ready(leaf):
            reason = f"{why}; starting its next skill {leaf.id!r}"
            return _decision(
                observation, mode, params, scores, Action.CLAIM, reason, role.id, leaf.id
            )
    first = unfinished[0]
    reason = f"{why}, but its next skill {first.id!r} waits for {list(tree.pending(first))}"
    return _decision(observation, mode, params, scores, Action.WAIT, reason, role.id, first.id)


def student(observation: Observation, params: PlannerParams) -> Decision:
    """Attractive force (paper §IV-1): act on the strongest cue, and only on a strong one.

    Holding and executing: ``CONTINUE``. Otherwise the best candidate (highest force; ties
    at random) counts only when its score is at least ``min_force``: then ``CLAIM`` it, or
    start its next skill when it is the held role, or ``ABORT`` the held role for it when it
    is another one. Below ``min_force``: ``WAIT`` for guidance.
    """
    mode, held = Mode.STUDENT, observation.role
    roles = candidates(observation)
    scores = score_roles(observation, roles, params.lookahead, params.aggregation, 1.0)
    if held is not None and observation.executing:
        reason = f"executing role {held!r} (force {scores[held].score:.3f}); continuing"
        return _decision(observation, mode, params, scores, Action.CONTINUE, reason, held)
    if not scores:
        reason = "no role to take: every role is done or held by another agent"
        return _decision(observation, mode, params, scores, Action.WAIT, reason)
    best, ties = most_desirable(observation, list(scores.values()))
    if held is not None and held in scores and scores[held].score == best.score:
        best, ties = scores[held], 1  # a tie never pulls the student off its own role
    cue = f"the strongest cue is role {best.role!r} with force {best.score:.3f}{_tie_note(ties)}"
    if best.score < params.min_force:
        reason = f"{cue}, below min_force {params.min_force:.3f}; waiting for guidance"
        return _decision(observation, mode, params, scores, Action.WAIT, reason, held)
    cue += f" (>= min_force {params.min_force:.3f})"
    if held is None:
        return _decision(
            observation, mode, params, scores, Action.CLAIM, f"{cue}; claiming it", best.role
        )
    if best.role != held:
        reason = (
            f"{cue}, the held role {held!r} has {scores[held].score:.3f}; releasing {held!r} "
            f"to claim {best.role!r}"
        )
        return _decision(observation, mode, params, scores, Action.ABORT, reason, best.role)
    return _start_next(observation, mode, params, scores, f"{cue}, the held role")


def peer(observation: Observation, params: PlannerParams) -> Decision:
    """Repulsive force (paper §IV-2): take the least contested role; abort for a clearly
    freer one; halt while crowded with nowhere to go.

    Not holding: ``CLAIM`` the most desirable candidate (least force; ties at random), or
    ``WAIT`` if there is none. Holding (executing, about to start, or halted), in order:

    1. the best unclaimed role that has a skill ready to start beats the held one by more
       than ``abort_threshold`` -> ``ABORT`` (``role`` = the one to switch to);
    2. halted -> ``RESUME`` once the held role's desirability is at or above
       ``halt_threshold``, else ``HALT`` (stay halted);
    3. no unclaimed role and desirability below ``halt_threshold`` -> ``HALT``;
    4. executing -> ``CONTINUE``;
    5. nothing of the held role can start because it waits for a node of an unclaimed role
       whose desirability is at or above ``halt_threshold`` -> ``ABORT`` to that role (a
       peer does the work it waits for when nobody else will);
    6. else start the next skill (``CLAIM`` with ``skill``) or ``WAIT`` for its
       preconditions.
    """
    mode, held = Mode.PEER, observation.role
    roles = candidates(observation)
    scores = score_roles(observation, roles, params.lookahead, params.aggregation, -1.0)
    if held is None:
        if not scores:
            reason = "no role to take: every role is done or held by another agent"
            return _decision(observation, mode, params, scores, Action.WAIT, reason)
        best, ties = most_desirable(observation, list(scores.values()))
        reason = (
            f"role {best.role!r} is the least contested (force {best.score:.3f}, desirability "
            f"{best.desirability:.3f}){_tie_note(ties)}; claiming it"
        )
        return _decision(observation, mode, params, scores, Action.CLAIM, reason, best.role)
    mine = scores[held].desirability
    unclaimed = [
        scores[role.id]
        for role in roles
        if role.id != held and not role.owners and _can_start(observation, role)
    ]
    halt = params.halt_threshold
    level = f"{mine:.3f} {'<' if mine < halt else '>='} halt_threshold {halt:.3f}"
    if unclaimed:
        best, ties = most_desirable(observation, unclaimed)
        margin = best.desirability - mine
        state = (
            f"the best unclaimed role {best.role!r} ({best.desirability:.3f}){_tie_note(ties)} "
            f"leads the held role {held!r} ({mine:.3f}) by {margin:+.3f}"
        )
        if margin > params.abort_threshold:
            reason = f"{state}, more than abort_threshold {params.abort_threshold:.3f}; aborting"
            return _decision(observation, mode, params, scores, Action.ABORT, reason, best.role)
        state += f", not more than abort_threshold {params.abort_threshold:.3f}"
    else:
        state = f"no role is unclaimed; the held role {held!r} has desirability {mine:.3f}"
    below = mine < halt
    if observation.halted:
        action = Action.HALT if below else Action.RESUME
        verdict = "staying halted" if below else "resuming"
        reason = f"{state}; halted, desirability {level}; {verdict}"
        return _decision(observation, mode, params, scores, action, reason, held)
    if below and not unclaimed:
        reason = f"{state}, below halt_threshold {halt:.3f}; halting"
        return _decision(observation, mode, params, scores, Action.HALT, reason, held)
    if observation.executing:
        reason = f"{state}; continuing"
        return _decision(observation, mode, params, scores, Action.CONTINUE, reason, held)
    blocker = _blocking_role(observation, held, scores, halt)
    if blocker is not None:
        waiting, role = blocker
        reason = (
            f"{state}; the held role's next skill waits for {waiting!r} of role {role!r}, which "
            f"nobody holds and is not crowded; switching to it"
        )
        return _decision(observation, mode, params, scores, Action.ABORT, reason, role)
    return _start_next(observation, mode, params, scores, state)


def _can_start(observation: Observation, role: RoleView) -> bool:
    """Whether some unfinished skill of ``role`` could start now (its requirements done): a
    peer never switches into a role where it could only wait."""
    tree = observation.tree
    return any(tree.ready(leaf) for leaf in role.next_skills(len(role.leaves)))


def _blocking_role(
    observation: Observation, held: str, scores: Scores, halt: float
) -> tuple[str, str] | None:
    """(pending node, role) when nothing of the held role can start because it waits for a
    node of an unclaimed, uncrowded role: a peer holding it would wait for ever, since
    nobody else will do that role's work (the construction task's ``place_red`` waits for
    ``push_blue``)."""
    tree = observation.tree
    unfinished = tree.role(held).next_skills(len(tree.role(held).leaves))
    if not unfinished or any(tree.ready(leaf) for leaf in unfinished):
        return None
    for node in tree.pending(unfinished[0]):
        for role in tree.roles:
            if role.id == held or role.done or role.owners:
                continue
            if node != role.id and node not in {leaf.id for leaf in role.leaves}:
                continue
            if scores[role.id].desirability >= halt:
                return node, role.id
    return None


def instructor(observation: Observation, params: PlannerParams) -> Decision:
    """Force as a trigger (paper §IV-3): teach skills in the preferred order.

    The lesson is the first skill of ``preferred_order`` that is not done. When the other
    agents' force on it (the strongest over its positions, or at its goal keyframe, the last
    position, as ``trigger_reading`` says) is at least ``trigger_threshold``, the student
    took it up: ``COMPLETE`` it (the executive completes it once the student's result holds,
    and the next decision moves to the next lesson). Otherwise ``TEACH`` it (the executive
    stages the demonstration). A lesson skill without positions can never trigger.
    Everything done: ``WAIT``.
    """
    mode, tree = Mode.INSTRUCTOR, observation.tree
    lesson = next(
        (
            tree.leaves[node]
            for node in observation.lessons
            if not tree.leaves[node].status.is_finished
        ),
        None,
    )
    if lesson is None:
        reason = "task complete: every skill in the preferred order is done"
        return _decision(observation, mode, params, {}, Action.WAIT, reason)
    score = score_lesson(observation, lesson, params.trigger_reading)
    scores = {lesson.role: score}
    trigger = params.trigger_threshold
    if not score.keyframe_forces[0]:
        reading = (
            f"lesson {lesson.id!r} (skill {lesson.skill!r}) has no keyframe positions, force 0"
        )
    else:
        where = "the goal" if params.trigger_reading == "goal" else "the workspace"
        reading = f"the student's force at {where} of lesson {lesson.id!r} is {score.score:.3f}"
    if score.score >= trigger:
        reason = f"{reading} (>= trigger_threshold {trigger:.3f}); the student took it up"
        return _decision(
            observation, mode, params, scores, Action.COMPLETE, reason, lesson.role, lesson.id
        )
    reason = f"{reading}, below trigger_threshold {trigger:.3f}; teaching it"
    return _decision(
        observation, mode, params, scores, Action.TEACH, reason, lesson.role, lesson.id
    )
