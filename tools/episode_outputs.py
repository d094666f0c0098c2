"""Record what ``cobench run --json`` prints for a grid of episodes, or compare with a record.

A refactor that must not change behaviour is checked with it: record on the old commit, then
compare on the new one. The grid is fig4, fig5 and fig6 under the social and random policies,
seeds 0-4, embedded and ``--distributed`` (60 runs). The distributed runs' ``pid`` and
``pids`` differ from run to run and are masked; every other byte must be the same.

    python tools/episode_outputs.py record DIR
    python tools/episode_outputs.py compare DIR      # exit 0 when all are identical

A run that differs is kept beside its record (``NAME.differs``), and the keys that differ are
printed.

It runs whichever ``cobench`` the interpreter imports: to record an older commit, check it out
beside this one and run with ``PYTHONPATH=OLD/src``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import re
import subprocess
import sys
from pathlib import Path

SCENARIOS = ("fig4", "fig5", "fig6")
POLICIES = ("social", "random")
SEEDS = range(5)
MODES = ("embedded", "distributed")
_PIDS = re.compile(rb'"(pids?)": (\d+|\[[\d, ]*\])')


def runs() -> list[tuple[str, str, int, str]]:
    """The grid, in the order it is run."""
    return list(itertools.product(SCENARIOS, POLICIES, SEEDS, MODES))


def output(scenario: str, policy: str, seed: int, mode: str) -> bytes:
    """What ``cobench run`` prints for one episode, pids masked."""
    argv = [sys.executable, "-m", "cobench", "run", scenario, "--seed", str(seed)]
    argv += ["--policy", policy, "--json"] + (["--distributed"] if mode == "distributed" else [])
    printed = subprocess.run(argv, capture_output=True, check=False, timeout=900).stdout
    return _PIDS.sub(rb'"\1": "masked"', printed)


def _differing_keys(path: Path, printed: bytes) -> str:
    """Which top-level keys of the JSON differ from the record (or why they cannot be read)."""
    try:
        recorded, now = json.loads(path.read_bytes()), json.loads(printed)
    except (OSError, ValueError) as error:
        return f"not comparable: {error}"
    keys = sorted(k for k in recorded.keys() | now.keys() if recorded.get(k) != now.get(k))
    return "keys " + ", ".join(keys)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("action", choices=["record", "compare"])
    parser.add_argument("folder", type=Path)
    args = parser.parse_args(argv)
    args.folder.mkdir(parents=True, exist_ok=True)
    differ = 0
    for run in runs():
        path = args.folder / ("-".join(map(str, run)) + ".json")
        printed = output(*run)
        if args.action == "record":
            path.write_bytes(printed)
        elif not path.is_file() or path.read_bytes() != printed:
            differ += 1
            kept = path.with_suffix(".differs")
            kept.write_bytes(printed)
            print(f"differs: {path.name} ({_differing_keys(path, printed)}; kept in {kept})")
    total = len(runs())
    print(f"{total} runs {'recorded' if args.action == 'record' else 'compared'}; {differ} differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
