"""The option groups the ``cobench`` commands share, defined once: the bus (``--connect``,
``--token``), the seed, JSON output and recording to MCAP.

Each command still says in its own words what the option means to it (whose token, which
seed), so the help reads right; the flag, its type and its default live here.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from cobench.scenarios.config import HAND_SOURCES

TOKEN_VARIABLE = "COBENCH_TOKEN"
"""The environment variable a bus token is read from, which keeps it out of the process list."""


def add_token(parser: argparse.ArgumentParser, help: str) -> None:
    """``--token``: the bus's shared secret, by default ``$COBENCH_TOKEN``."""
    parser.add_argument("--token", default=os.environ.get(TOKEN_VARIABLE), help=help)


def add_manager_key(parser: argparse.ArgumentParser) -> None:
    """``--manager-key HEX``: the task tree manager's public key, by default
    ``$COBENCH_MANAGER_KEY``."""
    parser.add_argument(
        "--manager-key",
        default=os.environ.get("COBENCH_MANAGER_KEY") or None,
        metavar="HEX",
        help="the task tree manager's public key (cobench manager-key FILE prints it): take "
        "only answers and task trees it signed, refusing any other server (default: "
        "$COBENCH_MANAGER_KEY)",
    )


def add_connect(
    parser: argparse.ArgumentParser,
    help: str,
    *,
    default: str | None = None,
    repeatable: bool = False,
    metavar: str | None = None,
) -> None:
    """``--connect ENDPOINT``: the peer (``repeatable``: peers) to join the bus through."""
    if repeatable:
        parser.add_argument(
            "--connect", action="append", default=default, metavar=metavar, help=help
        )
    else:
        parser.add_argument("--connect", default=default, metavar=metavar, help=help)


def add_seed(parser: argparse.ArgumentParser, help: str) -> None:
    """``--seed N`` (default 0): what seeds the run's random generators."""
    parser.add_argument("--seed", type=int, default=0, help=help)


def add_hand(parser: argparse.ArgumentParser) -> None:
    """``--hand model|tracker``: where the robot's hand samples come from."""
    parser.add_argument(
        "--hand",
        choices=list(HAND_SOURCES),
        default="model",
        help="the robot's hand samples: model (the true hand with the tracker's fitted error, "
        "latency and misses; default) or tracker (the hand tracker on the virtual Kinect's "
        "rendered point clouds, 15 Hz; about 8x slower)",
    )


def add_json(parser: argparse.ArgumentParser, help: str = "print one JSON object") -> None:
    """``--json``: print the result as JSON instead of text."""
    parser.add_argument("--json", action="store_true", help=help)


def add_record(parser: argparse.ArgumentParser, help: str) -> None:
    """``--record FILE.mcap``: record the run's topics to an MCAP file."""
    parser.add_argument("--record", type=Path, metavar="FILE.mcap", help=help)
