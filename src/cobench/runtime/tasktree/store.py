"""Durable log of a task tree in SQLite: every accepted change, written before it is answered.

The database holds the task definition and the ordered log of accepted requests
``(version, op, node, agent, request_id)``. The tree is rebuilt by replaying the log on the
definition (the rules are deterministic), so a restart, even after ``kill -9``, comes back at
the same version and state. WAL journal with ``synchronous=FULL``: a commit is on disk when it
returns. Many requests can share one commit (group commit), which keeps throughput up.
"""

from __future__ import annotations

import fcntl
import json
import sqlite3
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO

from cobench.tasks import Change, TaskDefinition, TaskTree, TaskTreeError

SCHEMA_VERSION = 1


class StoreError(RuntimeError):
    """The database cannot be used for this task (another task's, corrupt, newer schema)."""


class TaskStore:
    """The SQLite file of one task tree manager."""

    def __init__(self, path: str | Path, *, synchronous: str = "FULL") -> None:
        if synchronous not in ("FULL", "NORMAL", "EXTRA"):
            raise ValueError(f"synchronous must be FULL, NORMAL or EXTRA, got {synchronous!r}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = _exclusive_lock(self.path)
        self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute(f"PRAGMA synchronous={synchronous}")
        self._db.execute("PRAGMA busy_timeout=5000")
        self._db.executescript(
            """
            CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
            CREATE TABLE IF NOT EXISTS changes (
                version INTEGER PRIMARY KEY,
                op TEXT NOT NULL,
                node TEXT NOT NULL,
                agent TEXT NOT NULL,
                request_id TEXT UNIQUE,
                at REAL NOT NULL
            );
            """
        )

    def open_tree(self, definition: TaskDefinition) -> TaskTree:
        """The tree as last persisted; a new database adopts ``definition``.

        Raises:
            StoreError: the database belongs to a different task definition, or its log does
                not replay (it was edited or corrupted).
        """
        stored = self._meta("definition")
        given = json.dumps(definition.to_dict(), sort_keys=True)
        if stored is None:
            self._db.execute("BEGIN IMMEDIATE")
            self._db.execute(
                "INSERT INTO meta VALUES ('schema', ?), ('definition', ?), ('task', ?)",
                (str(SCHEMA_VERSION), given, definition.name),
            )
            self._db.execute("COMMIT")
        elif stored != given:
            raise StoreError(
                f"{self.path} holds the state of a different definition of task "
                f"{self._meta('task')!r}; use another --db, or delete this file to start over"
            )
        schema = int(self._meta("schema") or SCHEMA_VERSION)
        if schema > SCHEMA_VERSION:
            raise StoreError(f"{self.path} has schema {schema}; this cobench reads up to 1")
        return self._replay(definition)

    def _replay(self, definition: TaskDefinition) -> TaskTree:
        tree = TaskTree(definition)
        rows = self._db.execute("SELECT version, op, node, agent FROM changes ORDER BY version")
        for version, op, node, agent in rows:
            try:
                change = tree.apply(op, node, agent)
            except TaskTreeError as error:
                raise StoreError(
                    f"{self.path}: logged change {version} ({op} {node} by {agent}) does not "
                    f"replay: {error}"
                ) from None
            if change.version != version:
                raise StoreError(f"{self.path}: log has a gap before version {version}")
        return tree

    def append(self, changes: Sequence[tuple[Change, str | None]]) -> None:
        """Persist accepted changes (with their request ids) in one transaction."""
        if not changes:
            return
        now = time.time()
        self._db.execute("BEGIN IMMEDIATE")
        try:
            self._db.executemany(
                "INSERT INTO changes VALUES (?, ?, ?, ?, ?, ?)",
                [
                    (c.version, str(c.op), c.node, c.agent, request_id, now)
                    for c, request_id in changes
                ],
            )
        except BaseException:
            self._db.execute("ROLLBACK")
            raise
        self._db.execute("COMMIT")

    def request(self, request_id: str) -> tuple[int, str, str, str] | None:
        """``(version, op, node, agent)`` of the accepted request with this id, if any."""
        row = self._db.execute(
            "SELECT version, op, node, agent FROM changes WHERE request_id = ?", (request_id,)
        ).fetchone()
        return None if row is None else (int(row[0]), str(row[1]), str(row[2]), str(row[3]))

    def history(self) -> list[tuple[int, str, str, str]]:
        """Every accepted change ``(version, op, node, agent)``, oldest first."""
        rows = self._db.execute("SELECT version, op, node, agent FROM changes ORDER BY version")
        return [(int(v), str(o), str(n), str(a)) for v, o, n, a in rows]

    def _meta(self, key: str) -> str | None:
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else str(row[0])

    def close(self) -> None:
        """Close the database and let another manager open it."""
        self._db.close()
        self._lock.close()


def read_history(path: str | Path) -> list[tuple[int, str, str, str]]:
    """The accepted changes in a manager's database, read-only: safe while the manager runs
    (for audits, benchmarks and tests; it takes no lock and writes nothing)."""
    uri = f"{Path(path).resolve().as_uri()}?mode=ro"
    db = sqlite3.connect(uri, uri=True)
    try:
        rows = db.execute("SELECT version, op, node, agent FROM changes ORDER BY version")
        return [(int(v), str(o), str(n), str(a)) for v, o, n, a in rows]
    finally:
        db.close()


def _exclusive_lock(path: Path) -> IO[bytes]:
    """Hold ``PATH.lock`` for as long as the store is open: one manager per database."""
    handle = open(path.with_name(path.name + ".lock"), "ab")  # noqa: SIM115 - held open
    try:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise StoreError(
            f"another task tree manager is using {path}; stop it, or give this one another --db"
        ) from None
    return handle
