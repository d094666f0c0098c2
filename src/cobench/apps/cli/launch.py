"""``cobench launch FILE``: start a set of nodes, supervise them, stop them together.

A launch file (YAML) names the nodes::

    endpoint: tcp/127.0.0.1:7447      # where the launcher's bus listens (the nodes' seed)
    token: null                       # or a secret; $COBENCH_TOKEN / --token also work
    nodes:
      - name: taskmanager
        kind: taskmanager             # a `cobench node` kind ...
        args: [--task, construction]
        restart: on-failure           # on-failure (default) | on-crash | always | never
        max_restarts: 10              # optional: then left ended (default: no limit)
      - name: logger
        command: [python, -c, "..."]  # ... or any command (cobench / python: this one's)
        env: {LOG_LEVEL: debug}

Everything is checked before anything starts (unknown keys, duplicate names, unknown kinds,
a kind's arguments, the token rule). Each node runs as a subprocess (``kind`` nodes as
``cobench node KIND ...`` with this interpreter), each line it writes prefixed with ``[name]``
(stdout to stdout, stderr to stderr); the launcher's own
lines start with ``[launch]``.

**The bus.** The launcher itself holds a Zenoh session listening on ``endpoint``: it is the
seed every ``kind`` node joins through (``--connect ENDPOINT``), each node listening on an
ephemeral port of the same host (``--listen tcp/HOST:0``) so that Zenoh's gossip links every
pair directly. A node that restarts finds the others again through the seed, and so does any
client connected to ``endpoint`` (``cobench tasks show --connect tcp/127.0.0.1:7447``). A
``kind`` node whose ``args`` give ``--listen`` or ``--connect`` is left as written.

**Supervision.** A node that exits is restarted as its ``restart`` says (``on-failure``: on a
non-zero exit or a signal; ``on-crash``: on a signal only) after a back-off of 0.5 s,
doubling up to 10 s, reset once it has stayed up 30 s; after 5 quick exits in a row it is
reported as failing (and still restarted).
``never`` nodes that end stay ended; the launcher exits by itself once no node runs or will
(0 if the last exits were all clean, else 1).

**Stopping.** SIGINT or SIGTERM: every node gets SIGTERM, and SIGKILL if it is still running
``stop_timeout`` s later (a second signal kills at once); then exit 0.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import NoReturn

from cobench.apps.cli import options
from cobench.apps.cli.node import configure as configure_node
from cobench.runtime.launch.spec import KindCheck, LaunchError, load_launch
from cobench.runtime.launch.supervisor import Supervisor
from cobench.runtime.signals import stop_on_signals

_DESCRIPTION = (__doc__ or "").split("\n\n", 1)[-1].rstrip("\n")


def add_parser(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``launch`` on the ``cobench`` parser."""
    parser = commands.add_parser(
        "launch",
        help="start, supervise and stop a set of nodes (a launch file)",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("file", help="a launch file, or the name of a shipped one (workbench)")
    options.add_token(parser, "the bus's token when the file names none (default: $COBENCH_TOKEN)")
    parser.add_argument(
        "--check", action="store_true", help="check the file, print the commands, start nothing"
    )
    parser.set_defaults(handler=run_launch)


def run_launch(args: argparse.Namespace) -> int:
    """Check the file, then run its nodes until SIGINT or SIGTERM: the exit code."""
    try:
        spec = load_launch(args.file, kinds=node_kinds(), token=args.token)
    except LaunchError as error:
        print(f"cobench launch: {error}", file=sys.stderr)
        return 2
    if args.check:
        for node in spec.nodes:
            print(f"{node.name} ({node.restart.value}): {' '.join(node.argv)}")
        return 0
    supervisor = Supervisor(spec)
    with stop_on_signals(also=supervisor.stop):
        return supervisor.run()


def node_kinds() -> dict[str, KindCheck]:
    """The ``cobench node`` kinds a launch file may name, each checking a node's ``args`` as
    ``cobench node KIND ARGS`` would parse them (``ValueError`` with argparse's message)."""
    parser = _CheckingParser(prog="cobench node")
    kinds = configure_node(parser)

    def check(kind: str) -> KindCheck:
        def parse(args: Sequence[str]) -> None:
            try:
                parser.parse_args([kind, *args])
            except _Refusal as error:
                raise ValueError(str(error)) from None

        return parse

    return {kind: check(kind) for kind in kinds.choices}


class _Refusal(Exception):
    pass


class _CheckingParser(argparse.ArgumentParser):
    """Raises instead of printing usage and exiting: a launch file's errors are reported
    together with the node they belong to."""

    def error(self, message: str) -> NoReturn:
        raise _Refusal(message)

    def exit(self, status: int = 0, message: str | None = None) -> NoReturn:
        raise _Refusal(message or "asked for help")
