"""The ``cobench taskmanager``, ``cobench tasks ...`` and ``cobench agent-key`` commands."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from cobench.runtime.signals import stop_on_signals

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def add_authenticate_argument(parser: argparse.ArgumentParser) -> None:
    """``--authenticate`` and ``--auth-secret``, of ``cobench taskmanager`` and ``cobench node
    taskmanager``."""
    parser.add_argument(
        "--authenticate",
        action="store_true",
        help="serve only requests signed with their agent's key (derived from --auth-secret: "
        "cobench agent-key AGENT); needs --auth-secret",
    )
    parser.add_argument(
        "--auth-secret",
        metavar="SECRET",
        help="the agents' secret, from which their keys are derived; only the manager and the "
        "operator hold it, and it must differ from --token (default: $COBENCH_AUTH_SECRET, "
        "which keeps it out of the process list); only with --authenticate",
    )


def add_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``taskmanager``, ``tasks`` and ``agent-key`` on the ``cobench`` parser."""
    manager = commands.add_parser(
        "taskmanager",
        help="run the task tree manager as its own process",
        description="Serves /task_tree/adjust and /task_tree/get, publishes /task_tree/state "
        "and /task_tree/events, and persists every accepted change to SQLite before answering.",
    )
    manager.add_argument("--task", default="construction", help="shipped task name or a path")
    manager.add_argument("--db", type=Path, help="SQLite file (default: per-user data dir)")
    manager.add_argument("--bus", choices=["zenoh"], default="zenoh", help="transport")
    manager.add_argument(
        "--listen",
        action="append",
        help=f"endpoint to listen on (repeatable; default {DEFAULT_ENDPOINT})",
    )
    manager.add_argument("--connect", action="append", default=[], help="peer to connect to")
    manager.add_argument(
        "--token",
        default=os.environ.get("COBENCH_TOKEN"),
        help="shared secret; required to listen beyond loopback (default: $COBENCH_TOKEN, "
        "which keeps it out of the process list)",
    )
    add_authenticate_argument(manager)
    manager.set_defaults(handler=run_manager)

    tasks = commands.add_parser(
        "tasks",
        help="show or change the task tree of a running manager",
        description="Talks to a task tree manager over Zenoh.",
    )
    tasks.add_argument("op", choices=["show", "claim", "release", "start", "complete", "fail"])
    tasks.add_argument("node", nargs="?", help="node id (all ops but show)")
    tasks.add_argument("--agent", help="the agent acting (all ops but show)")
    tasks.add_argument("--connect", default=DEFAULT_ENDPOINT, help="the manager's endpoint")
    tasks.add_argument(
        "--token",
        default=os.environ.get("COBENCH_TOKEN"),
        help="the manager's token, if it has one (default: $COBENCH_TOKEN)",
    )
    tasks.add_argument(
        "--agent-key",
        default=os.environ.get("COBENCH_AGENT_KEY"),
        help="sign the request with this agent key, for a manager run with --authenticate "
        "(cobench agent-key AGENT prints it; default: $COBENCH_AGENT_KEY)",
    )
    tasks.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for answers")
    tasks.add_argument("--json", action="store_true", help="print JSON")
    tasks.set_defaults(handler=run_tasks)

    key = commands.add_parser(
        "agent-key",
        help="print the key an agent signs task tree requests with",
        description="Derives AGENT's key from the agents' secret, for a task manager run "
        "with --authenticate. Give each agent's process only its own key (cobench tasks "
        "--agent-key, $COBENCH_AGENT_KEY; the gateway: cobench node gateway --agent-key), "
        "and the secret to no one but the manager.",
    )
    key.add_argument("agent", help="the agent id (robot, human, ...)")
    key.add_argument(
        "--auth-secret",
        default=os.environ.get("COBENCH_AUTH_SECRET"),
        metavar="SECRET",
        help="the agents' secret, as the manager has it (default: $COBENCH_AUTH_SECRET)",
    )
    key.set_defaults(handler=run_agent_key)


def run_manager(args: argparse.Namespace) -> int:
    """Run the manager until SIGINT or SIGTERM."""
    from cobench.paths import default_task_db
    from cobench.runtime.auth import AgentAuthenticator, check_secret
    from cobench.runtime.endpoints import EndpointError
    from cobench.runtime.tasktree.manager import TaskTreeManager
    from cobench.runtime.tasktree.store import StoreError, TaskStore
    from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions
    from cobench.tasks import TaskDefinitionError, load_task_definition

    listen = tuple(args.listen or [DEFAULT_ENDPOINT])
    authenticator = None
    given = getattr(args, "auth_secret", None)
    authenticate = bool(getattr(args, "authenticate", False))
    if given and not authenticate:
        print(
            "cobench taskmanager: --auth-secret without --authenticate: this manager would "
            "authenticate no one; add --authenticate, or leave the secret out",
            file=sys.stderr,
        )
        return 2
    if authenticate:
        secret = given or os.environ.get("COBENCH_AUTH_SECRET")
        if not secret:
            print(
                "cobench taskmanager: --authenticate needs the agents' secret, from which their "
                "keys are derived: give --auth-secret SECRET (or set $COBENCH_AUTH_SECRET), "
                "one that only this manager and the operator hold",
                file=sys.stderr,
            )
            return 2
        try:
            authenticator = AgentAuthenticator(check_secret(secret, args.token))
        except ValueError as error:
            print(f"cobench taskmanager: {error}", file=sys.stderr)
            return 2
    try:
        options = ZenohOptions(listen=listen, connect=tuple(args.connect), token=args.token)
        definition = load_task_definition(args.task)
    except (EndpointError, TaskDefinitionError, FileNotFoundError) as error:
        print(f"cobench taskmanager: {error}", file=sys.stderr)
        return 2
    db = args.db or default_task_db(definition.name)
    try:
        store = TaskStore(db)
        manager_bus = ZenohBus(options)
    except (ConnectionError, OSError) as error:
        print(f"cobench taskmanager: {error}", file=sys.stderr)
        return 2
    try:
        manager = TaskTreeManager(definition, store, manager_bus, authenticator=authenticator)
    except StoreError as error:
        print(f"cobench taskmanager: {error}", file=sys.stderr)
        manager_bus.close()
        return 2
    with stop_on_signals() as stop, manager:
        print(
            f"task tree manager: task {definition.name!r} at version {manager.version}, "
            f"listening on {', '.join(listen)}, db {db}"
            + (", authenticating agents" if authenticator is not None else ""),
            flush=True,
        )
        stop.wait()
    manager_bus.close()
    store.close()
    return 0


def run_tasks(args: argparse.Namespace) -> int:
    """One request to a running manager; exit 1 if it is refused, 2 if it cannot be made."""
    from cobench.apps.views.tasktree_text import render_snapshot
    from cobench.runtime.bus import ServiceUnavailableError
    from cobench.runtime.endpoints import EndpointError
    from cobench.runtime.tasktree.client import TaskTreeClient
    from cobench.tasks import TaskTreeError

    if args.op != "show" and (not args.node or not args.agent):
        print(f"cobench tasks {args.op}: give a NODE and --agent AGENT", file=sys.stderr)
        return 2
    keys = None
    if args.op != "show" and args.agent_key:
        keys = {args.agent: args.agent_key}
    try:
        client = TaskTreeClient.connect(
            args.connect, token=args.token, timeout=args.timeout, keys=keys
        )
    except (ConnectionError, EndpointError, ValueError) as error:  # ValueError: a bad key
        print(f"cobench tasks: {error}", file=sys.stderr)
        return 2
    with client:
        try:
            if args.op == "show":
                snapshot = client.snapshot()
                print(json.dumps(snapshot, indent=2) if args.json else render_snapshot(snapshot))
                return 0
            version = client.apply(args.op, args.node, args.agent)
        except TaskTreeError as error:
            print(f"refused: {error}", file=sys.stderr)
            return 1
        except ServiceUnavailableError as error:
            print(f"cobench tasks: {error}", file=sys.stderr)
            return 2
    if args.json:
        print(json.dumps({"ok": True, "version": version}))
    else:
        print(f"ok: {args.op} {args.node} by {args.agent}, version {version}")
    return 0


def run_agent_key(args: argparse.Namespace) -> int:
    """Print AGENT's key; exit 2 without a usable agents' secret."""
    from cobench.runtime.auth import agent_key, check_secret

    if not args.auth_secret:
        print(
            "cobench agent-key: give the agents' secret: --auth-secret SECRET (or set "
            "$COBENCH_AUTH_SECRET), the one the task manager runs with",
            file=sys.stderr,
        )
        return 2
    try:
        # $COBENCH_TOKEN, where set, is the transport token: a manager refuses it as the secret.
        check_secret(args.auth_secret, os.environ.get("COBENCH_TOKEN"))
        key = agent_key(args.auth_secret, args.agent)
    except ValueError as error:
        print(f"cobench agent-key: {error}", file=sys.stderr)
        return 2
    print(key)
    return 0
