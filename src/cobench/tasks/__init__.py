"""Hierarchical task trees (docs/design.md §3): roles that agents claim, skills they run.

Pure core: definitions are parsed and validated into immutable specs, and a
:class:`TaskTree` applies claim / release / start / complete / fail requests, refusing any
that break the rules and numbering every accepted change. The file format is documented in
``docs/task-format.md``.

>>> tree = load_task("construction")
>>> tree.available_roles()
('join_bases', 'place_top')
>>> tree.claim("join_bases", "robot").version
1
"""

from cobench.tasks.catalog import load_task, load_task_definition, shipped_tasks
from cobench.tasks.definition import TaskDefinition
from cobench.tasks.errors import (
    AlreadyClaimedError,
    InvalidRequestError,
    InvalidTransitionError,
    NotOwnerError,
    PreconditionError,
    SnapshotError,
    TaskDefinitionError,
    TaskTreeError,
    UnknownNodeError,
)
from cobench.tasks.model import Change, Kind, NodeSpec, NodeState, Op, Status
from cobench.tasks.parsing import load_definition, parse_definition, parse_text
from cobench.tasks.snapshot import SnapshotMemo, snapshot_node, state_problems
from cobench.tasks.tree import TaskTree

__all__ = [
    "AlreadyClaimedError",
    "Change",
    "InvalidRequestError",
    "InvalidTransitionError",
    "Kind",
    "NodeSpec",
    "NodeState",
    "NotOwnerError",
    "Op",
    "PreconditionError",
    "SnapshotError",
    "SnapshotMemo",
    "Status",
    "TaskDefinition",
    "TaskDefinitionError",
    "TaskTree",
    "TaskTreeError",
    "UnknownNodeError",
    "load_definition",
    "load_task",
    "load_task_definition",
    "parse_definition",
    "parse_text",
    "shipped_tasks",
    "snapshot_node",
    "state_problems",
]
