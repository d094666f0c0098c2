"""Checks before a node resumes an episode from its journal: the task tree manager must be
the one the journal was answered by, not a fresh one."""

from __future__ import annotations

from collections.abc import Callable

from cobench.runtime.bus import Bus
from cobench.runtime.codec import decode
from cobench.runtime.distributed.journal import JournalBus
from cobench.runtime.identity import ServerVerifier
from cobench.runtime.tasktree.client import TaskTreeClient
from cobench.runtime.tasktree.manager import ADJUST, GET
from cobench.runtime.tasktree.messages import AdjustReply, GetReply
from cobench.runtime.tasktree.patient import PatientTaskTree


def journal_version(journal: JournalBus) -> int | None:
    """The newest version of the task tree the journal's answers saw (None: none)."""
    adjusted = (decode(answer, AdjustReply) for answer in journal.answers(ADJUST))
    read = (decode(answer, GetReply) for answer in journal.answers(GET))
    versions = [reply.version for reply in adjusted if reply.ok]
    versions += [int(reply.snapshot["version"]) for reply in read if reply.ok]
    return max(versions) if versions else None


def manager_version(bus: Bus, patience: float, manager: ServerVerifier | None = None) -> int:
    """The version of the manager's tree on ``bus``, asked patiently (it may be starting);
    with ``manager``, only its signed answer counts."""
    tree = PatientTaskTree(TaskTreeClient(bus, manager=manager), patience=patience)
    try:
        return int(tree.snapshot()["version"])
    finally:
        tree.close()


def check_same_manager(journal: JournalBus, version: Callable[[], int]) -> None:
    """``RuntimeError`` if the manager's tree (``version()``, asked only when the journal saw
    one) is behind the newest version the journal saw: it is not the episode's manager."""
    seen = journal_version(journal)
    if seen is None:
        return
    now = version()
    if now < seen:
        raise RuntimeError(
            f"the task tree manager's tree is at version {now}, but this episode's journal "
            f"({journal.path}) saw it at version {seen}: it is not the manager the episode "
            "ran with (a new --db?); give a new --journal for a new episode"
        )
