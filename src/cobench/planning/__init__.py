"""Role planning by social force (paper §III-D and §IV, docs/design.md §5).

Pure core: an :class:`Observation` (time, snapshot, the other agents' force, keyframe
positions, what this agent holds) goes in, a :class:`Decision` (action, role, skill, the
scores with their per-keyframe parts, the reason and the thresholds) comes out. The same
observation always gives the same decision; ties are broken by a generator seeded from it.

- student: force attracts; act on the strongest cue once it reaches ``min_force``;
- peer: force repels; take the least contested role, abort for a clearly freer one, halt
  while crowded with nowhere to go;
- instructor: force triggers; teach skills in a preferred order until the student takes
  each up.
"""

from cobench.planning.decision import Decision
from cobench.planning.errors import ObservationError
from cobench.planning.modes import Action, Mode
from cobench.planning.observation import ForceFn, Observation, other_agents_force
from cobench.planning.params import Aggregation, PlannerParams
from cobench.planning.planner import RolePlanner, decide
from cobench.planning.policies import candidates
from cobench.planning.scoring import CandidateScore, tie_rng
from cobench.planning.taskview import RoleView, SkillLeaf, TaskView, read_task_view

__all__ = [
    "Action",
    "Aggregation",
    "CandidateScore",
    "Decision",
    "ForceFn",
    "Mode",
    "Observation",
    "ObservationError",
    "PlannerParams",
    "RolePlanner",
    "RoleView",
    "SkillLeaf",
    "TaskView",
    "candidates",
    "decide",
    "other_agents_force",
    "read_task_view",
    "tie_rng",
]
