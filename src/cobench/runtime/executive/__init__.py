"""The cooperative executive: one robot agent's planner decisions carried out on its arms and
the task tree, under a speed-and-separation monitor (issue 7; paper §III-B)."""

from cobench.runtime.executive.executive import (
    ArmReading,
    CooperativeExecutive,
    Event,
    ExecutiveParams,
    ExecutiveView,
    GoalCheck,
    Senses,
    TaskTreePort,
    Work,
    zero_force,
)
from cobench.runtime.executive.plans import NodePlan, PlanError, keyframe_positions, plan_nodes

__all__ = [
    "ArmReading",
    "CooperativeExecutive",
    "Event",
    "ExecutiveParams",
    "ExecutiveView",
    "GoalCheck",
    "NodePlan",
    "PlanError",
    "Senses",
    "TaskTreePort",
    "Work",
    "keyframe_positions",
    "plan_nodes",
    "zero_force",
]
