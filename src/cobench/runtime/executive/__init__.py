"""The cooperative executive: one robot agent's planner decisions carried out on its arms and
the task tree, under a speed-and-separation monitor (paper §III-B).

Modules: ``executive`` (the :class:`CooperativeExecutive`), ``guards`` (the separation,
stale-stream and emergency stop guards below the planner), ``emergency`` (the emergency stop
on the bus: its topics, the arm owner's node, the executive's heartbeat), ``ports`` (its
boundary: the task tree it needs, the view an episode has of it, events), ``senses`` (a
tick's inputs), ``params`` (its rates and guards), ``jobs`` (what an arm is doing),
``approach`` (an instructor's approach to a demonstration) and ``plans`` (which arm runs each
skill node).
"""

from cobench.runtime.executive.executive import CooperativeExecutive
from cobench.runtime.executive.jobs import Work
from cobench.runtime.executive.params import Demonstration, ExecutiveParams, Workspace
from cobench.runtime.executive.plans import (
    NodePlan,
    PlanError,
    keyframe_positions,
    plan_nodes,
    workspace_positions,
)
from cobench.runtime.executive.ports import Event, ExecutiveView, GoalCheck, TaskTreePort
from cobench.runtime.executive.reinforce import SkillReinforcer
from cobench.runtime.executive.senses import ArmReading, Senses, zero_force

__all__ = [
    "ArmReading",
    "CooperativeExecutive",
    "Demonstration",
    "Event",
    "ExecutiveParams",
    "ExecutiveView",
    "GoalCheck",
    "NodePlan",
    "PlanError",
    "Senses",
    "SkillReinforcer",
    "TaskTreePort",
    "Work",
    "Workspace",
    "keyframe_positions",
    "plan_nodes",
    "workspace_positions",
    "zero_force",
]
