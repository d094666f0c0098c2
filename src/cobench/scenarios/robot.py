"""The scenario robot, the same wherever it runs: in the episode's process or as its own node
(``cobench node executive``): its cooperative executive on the shipped skills, the goal checks
it confirms skills with, and its social force estimator's parameters."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from cobench.planning import Mode, RolePlanner, read_task_view
from cobench.robot.controller import ArmController
from cobench.runtime.executive import (
    CooperativeExecutive,
    Demonstration,
    ExecutiveParams,
    NodePlan,
    TaskTreePort,
    Workspace,
    plan_nodes,
)
from cobench.scenarios.config import Policy, ScenarioConfig
from cobench.scene import layout, predicates
from cobench.sim.skill_world import arm_solver
from cobench.skills.features import World, retarget
from cobench.skills.library import shipped_library
from cobench.socialforce import SocialForceParams
from cobench.tasks import TaskTree, load_task_definition

ROBOT = "robot"
"""The robot's agent id."""

CUE_PERIOD = 0.05
"""How often a cue the robot is told instead of a force (a baseline's, the intent filter's) is
worked out again (s): the planner's decision period."""

TASK = "construction"
"""The task every scenario of the suite builds."""

LOCATED = 0.08
"""A student's hand this close (m) to the blue block's centre has located it."""

FIG6_LESSONS = ("locate_blue", "push_blue", "pickup_red", "place_red")
"""What the instructor robot teaches by default, in the paper's order (Fig. 6)."""


WorldCheck = Callable[[predicates.WorldState], bool]


def _node_checks(
    state: Callable[[], predicates.WorldState], located: WorldCheck
) -> Callable[[str], bool | None]:
    """Whether a construction skill node's result holds in the world as ``state()`` gives it
    now (``None`` for a node without a predicate); ``located`` is what locating blue means."""
    checks: dict[str, WorldCheck] = {
        "locate_blue": located,
        "push_blue": predicates.bases_joined,
        "pickup_red": lambda s: predicates.block_lifted(s, "red_block"),
        "place_red": predicates.red_on_top,
    }

    def confirm(node: str) -> bool | None:
        check = checks.get(node)
        return None if check is None else check(state())

    return confirm


def goal_check(state: Callable[[], predicates.WorldState]) -> Callable[[str], bool | None]:
    """The executive's ``confirm``: whether a construction skill node's goal holds in the
    world as ``state()`` gives it now (``None`` for a node without a predicate)."""
    return _node_checks(
        state, lambda s: predicates.block_reached(s, "right_arm", "blue_block", 0.09)
    )


def lesson_check(state: Callable[[], predicates.WorldState]) -> Callable[[str], bool | None]:
    """The instructor's ``confirm_lesson``: whether the student's result of a lesson holds in
    the world (``None`` for a node without a predicate): the person's hand at the blue block
    (locate), the bases joined (push), the top piece lifted (pick up) or on the bases
    (place)."""
    return _node_checks(state, lambda s: predicates.block_reached(s, "hand", "blue_block", LOCATED))


def lesson_order(config: ScenarioConfig) -> tuple[str, ...] | None:
    """What the robot teaches, in order (instructor, or a robot whose mode may become it),
    or its preferred order (``None``)."""
    if config.order is None and (config.mode is Mode.INSTRUCTOR or config.policy is Policy.ROLES):
        return FIG6_LESSONS
    return config.order


def planner_mode(config: ScenarioConfig) -> Mode:
    """The behaviour the robot's planner runs under ``config``'s policy: the scenario's mode,
    except that without social force a student or a peer robot follows its cue as a student
    (fixed order) or picks roles as a peer with no force (random)."""
    if config.mode is not Mode.INSTRUCTOR:
        if config.policy is Policy.RANDOM:
            return Mode.PEER
        if config.policy is Policy.FIXED_ORDER:
            return Mode.STUDENT
    return config.mode


def demonstration(config: ScenarioConfig) -> Demonstration:
    """How the instructor shows its lessons under ``config``'s policy."""
    if config.policy is Policy.FULL_DEMO:
        return Demonstration.FULL
    if config.policy is Policy.NO_DEMO:
        return Demonstration.NONE
    return Demonstration.STAGED


def senses_the_person(config: ScenarioConfig) -> bool:
    """Whether the robot pauses on a stale hand stream (peer mode): every policy that reads
    the person does; the random and fixed-order robots do not look."""
    return config.policy not in (Policy.RANDOM, Policy.FIXED_ORDER)


def robot_executive(
    config: ScenarioConfig,
    tree: TaskTreePort,
    plans: Mapping[str, NodePlan],
    controllers: Mapping[str, ArmController],
    world: World,
    state: Callable[[], predicates.WorldState],
) -> CooperativeExecutive:
    """The scenario robot's executive, the same wherever it runs: in the episode's process
    or as its own node (``cobench node executive``). ``state`` gives the world predicates
    their snapshot; IK needs no simulator (:func:`arm_solver`)."""
    reading = config.reading
    params = ExecutiveParams(
        pause_when_stale=senses_the_person(config),
        round_pause=1.5,
        workspace=Workspace(reading.workspace),
        demonstration=demonstration(config),
    )
    rest = shipped_library().load("rest")
    return CooperativeExecutive(
        ROBOT,
        RolePlanner(planner_mode(config), reading.planner),
        tree,
        plans,
        controllers,
        world,
        {arm: arm_solver(arm) for arm in layout.ARM_NAMES},
        layout.arm_base_pose,
        {arm: retarget(rest, arm) for arm in layout.ARM_NAMES},
        confirm=goal_check(state),
        confirm_lesson=lesson_check(state),
        order=lesson_order(config),
        params=params,
        seed=config.seed,
    )


def social_force_params(config: ScenarioConfig) -> SocialForceParams:
    """The estimator's parameters for ``config`` (its force reading's window, axes, lead and
    ellipse floor)."""
    return config.reading.estimator


def places_of(regions: Callable[[str], np.ndarray], nodes: Iterable[str]) -> np.ndarray | None:
    """Where the skills of ``nodes`` work, in the table plane ((K, 2), from ``regions``, node
    -> its keyframe positions); None when none of them has a place."""
    points = [p for p in (regions(node)[:, :2] for node in nodes) if len(p)]
    return np.concatenate(points) if points else None


def plans_of(snapshot: Mapping[str, Any]) -> dict[str, NodePlan]:
    """How the skill nodes of a construction task snapshot run with the shipped skills."""
    library = shipped_library()
    view = read_task_view(snapshot)
    skills = {leaf.skill: library.load(leaf.skill) for leaf in view.leaves.values()}
    return plan_nodes(view, skills)


def task_plans() -> dict[str, NodePlan]:
    """How the construction task's skill nodes run with the shipped skills."""
    return plans_of(TaskTree(load_task_definition(TASK)).snapshot())
