"""The task tree as a service: manager node, its SQLite log, clients and messages."""

from cobench.runtime.tasktree.client import NotPersistedError, TaskTreeClient
from cobench.runtime.tasktree.manager import ADJUST, EVENTS, GET, STATE, TaskTreeManager
from cobench.runtime.tasktree.messages import AdjustReply, AdjustRequest, GetReply
from cobench.runtime.tasktree.store import StoreError, TaskStore

__all__ = [
    "ADJUST",
    "EVENTS",
    "GET",
    "STATE",
    "AdjustReply",
    "AdjustRequest",
    "GetReply",
    "NotPersistedError",
    "StoreError",
    "TaskStore",
    "TaskTreeClient",
    "TaskTreeManager",
]
