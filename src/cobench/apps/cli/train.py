"""The ``cobench train`` command: teach a skill on the simulated arm from standard input.

Each line is one ``TrainingSession`` command; a bad one is reported (``error: ...``) and
changes nothing. Exit status: 0 once the skill is saved; 1 if cancelled or the input ended
first; 2 if the session could not start (a bad name, an unknown object), with the message on
stderr.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import TextIO

from cobench.runtime.training.session import HELP, CommandError, TrainingSession
from cobench.sim.workbench import Workbench
from cobench.skills.library import SkillLibrary, default_library
from cobench.skills.model import SkillError
from cobench.skills.trainer import TrainerError

__all__ = ["main", "run"]


def run(session: TrainingSession, lines: Iterable[str], out: TextIO = sys.stdout) -> int:
    """Feed ``lines`` to the session; 0 once saved, 1 if cancelled or input ended first."""
    out.write(session.describe() + "\n")
    for line in lines:
        try:
            outcome = session.execute(line)
        except CommandError as error:
            out.write(f"error: {error}\n")
            continue
        if outcome.message:
            out.write(outcome.message + "\n")
        if outcome.done:
            return 0 if outcome.skill is not None else 1
    out.write("input ended before 'finish'; nothing saved\n")
    return 1


def main(args: argparse.Namespace) -> int:
    """``cobench train`` (arguments from the CLI's parser)."""
    name = str(args.name)
    arm = str(args.arm)
    directory = args.library
    library = SkillLibrary(Path(directory)) if directory else default_library()
    bench = Workbench(seed=0)
    try:
        session = TrainingSession(bench, arm, name, library, reference=args.reference)
    except (SkillError, TrainerError, KeyError) as error:
        print(f"cobench train: {error}", file=sys.stderr)
        return 2
    print(f"training {name!r} on {arm}" + (" (merging)" if session.merging else ""))
    print(HELP)
    return run(session, sys.stdin)
