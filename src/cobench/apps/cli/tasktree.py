"""The ``cobench taskmanager``, ``cobench tasks ...`` and ``cobench agent-key`` commands."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from cobench.apps.cli import options
from cobench.runtime.nodes.serve import DEFAULT_ENDPOINT, BusOptions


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
    parser.add_argument(
        "--sign-key",
        type=Path,
        metavar="FILE",
        help="sign every reply and message with the private key in FILE (cobench manager-key "
        "FILE makes one and prints its public key); nodes given that public key "
        "(--manager-key) refuse any other server that answers or publishes as the manager",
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
    options.add_token(
        manager,
        "shared secret; required to listen beyond loopback (default: $COBENCH_TOKEN, "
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
    options.add_connect(tasks, "the manager's endpoint", default=DEFAULT_ENDPOINT)
    options.add_token(tasks, "the manager's token, if it has one (default: $COBENCH_TOKEN)")
    tasks.add_argument(
        "--agent-key",
        default=os.environ.get("COBENCH_AGENT_KEY"),
        help="sign the request with this agent key, for a manager run with --authenticate "
        "(cobench agent-key AGENT prints it; default: $COBENCH_AGENT_KEY)",
    )
    options.add_manager_key(tasks)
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

    server_key = commands.add_parser(
        "manager-key",
        help="make the task tree manager's signing key and print its public key",
        description="Writes a new Ed25519 private key to FILE (readable by its owner only; "
        "an existing FILE is kept) and prints its public key. Give the manager FILE "
        "(--sign-key FILE) and every other node the public key (--manager-key HEX, "
        "$COBENCH_MANAGER_KEY): they then refuse answers and task trees the manager did "
        "not sign, from a rogue node holding the bus token.",
    )
    server_key.add_argument("file", type=Path, help="where the private key is (or goes)")
    server_key.set_defaults(handler=run_manager_key)


def run_manager(args: argparse.Namespace) -> int:
    """Run the manager until SIGINT or SIGTERM (``cobench taskmanager``, ``cobench node
    taskmanager``)."""
    from cobench.runtime.nodes.kinds.taskmanager import TaskManagerOptions, run_taskmanager

    bus = BusOptions(listen=tuple(args.listen or ()), connect=tuple(args.connect), token=args.token)
    options = TaskManagerOptions(
        task=args.task,
        db=args.db,
        bus=bus,
        authenticate=args.authenticate,
        auth_secret=args.auth_secret,
        sign_key=args.sign_key,
    )
    return run_taskmanager(options)


def run_manager_key(args: argparse.Namespace) -> int:
    """``cobench manager-key FILE``: make the key if there is none, print its public key."""
    from cobench.runtime.identity import ServerKey

    path: Path = args.file
    try:
        if path.exists():
            key = ServerKey.from_file(path)
            print(f"cobench manager-key: {path} exists; its public key:", file=sys.stderr)
        else:
            key = ServerKey.generate()
            key.save(path)
    except (ValueError, OSError) as error:
        print(f"cobench manager-key: {error}", file=sys.stderr)
        return 2
    print(key.public)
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
    from cobench.runtime.identity import ServerVerifier

    keys = None
    if args.op != "show" and args.agent_key:
        keys = {args.agent: args.agent_key}
    try:
        manager = None if args.manager_key is None else ServerVerifier(args.manager_key)
        client = TaskTreeClient.connect(
            args.connect, token=args.token, timeout=args.timeout, keys=keys, manager=manager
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
