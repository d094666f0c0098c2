"""The task tree manager as its own process (``cobench taskmanager``, ``cobench node
taskmanager``): it serves ``/task_tree/adjust`` and ``/task_tree/get``, publishes
``/task_tree/state`` and ``/task_tree/events``, and persists every accepted change to SQLite
before answering.

Unlike the other nodes, it listens on ``tcp/127.0.0.1:7447`` unless told and connects nowhere:
a manager started by hand is the peer the other nodes join through.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

from cobench.runtime.nodes.serve import DEFAULT_ENDPOINT, BusOptions
from cobench.runtime.signals import stop_on_signals


@dataclass(frozen=True, slots=True)
class TaskManagerOptions:
    """What a task tree manager serves, where, and whom it serves.

    Attributes:
        task: a shipped task's name or a task file's path.
        db: its SQLite file (None: the per-user data dir's file for the task).
        bus: where it listens (default ``tcp/127.0.0.1:7447``) and connects (nowhere).
        authenticate: serve only requests signed with their agent's key.
        auth_secret: the agents' secret their keys are derived from (None: with
            ``authenticate``, ``$COBENCH_AUTH_SECRET``); only with ``authenticate``.
        sign_key: the file of the key it signs its replies and messages with (None: it
            signs nothing).
    """

    task: str
    db: Path | None
    bus: BusOptions
    authenticate: bool = False
    auth_secret: str | None = None
    sign_key: Path | None = None


def run_taskmanager(options: TaskManagerOptions) -> int:
    """Run the manager until SIGINT or SIGTERM: the exit code (2 if it could not start)."""
    from cobench.paths import default_task_db
    from cobench.runtime.auth import AgentAuthenticator, check_secret
    from cobench.runtime.endpoints import EndpointError
    from cobench.runtime.identity import ServerKey
    from cobench.runtime.tasktree.manager import TaskTreeManager
    from cobench.runtime.tasktree.store import StoreError, TaskStore
    from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions
    from cobench.tasks import TaskDefinitionError, load_task_definition

    listen = options.bus.listen or (DEFAULT_ENDPOINT,)
    authenticator = None
    given = options.auth_secret
    if given and not options.authenticate:
        return _refuse(
            "--auth-secret without --authenticate: this manager would authenticate no one; "
            "add --authenticate, or leave the secret out"
        )
    if options.authenticate:
        secret = given or os.environ.get("COBENCH_AUTH_SECRET")
        if not secret:
            return _refuse(
                "--authenticate needs the agents' secret, from which their keys are derived: "
                "give --auth-secret SECRET (or set $COBENCH_AUTH_SECRET), one that only this "
                "manager and the operator hold"
            )
        try:
            authenticator = AgentAuthenticator(check_secret(secret, options.bus.token))
        except ValueError as error:
            return _refuse(error)
    try:
        zenoh = ZenohOptions(listen=listen, connect=options.bus.connect, token=options.bus.token)
        definition = load_task_definition(options.task)
        signer = None if options.sign_key is None else ServerKey.from_file(options.sign_key)
    except (EndpointError, TaskDefinitionError, FileNotFoundError, ValueError) as error:
        return _refuse(error)
    db = options.db or default_task_db(definition.name)
    try:
        store = TaskStore(db)
        manager_bus = ZenohBus(zenoh)
    except (ConnectionError, OSError) as error:
        return _refuse(error)
    try:
        manager = TaskTreeManager(
            definition, store, manager_bus, authenticator=authenticator, signer=signer
        )
    except StoreError as error:
        refused = _refuse(error)
        manager_bus.close()
        return refused
    with stop_on_signals() as stop, manager:
        print(
            f"task tree manager: task {definition.name!r} at version {manager.version}, "
            f"listening on {', '.join(listen)}, db {db}"
            + (", authenticating agents" if authenticator is not None else "")
            + (f", signing as {signer.public}" if signer is not None else ""),
            flush=True,
        )
        stop.wait()
    manager_bus.close()
    store.close()
    return 0


def _refuse(why: object) -> int:
    """Say on stderr why the manager cannot start: its exit code, 2."""
    print(f"cobench taskmanager: {why}", file=sys.stderr)
    return 2
