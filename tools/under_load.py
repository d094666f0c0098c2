"""Run a selection of tests again and again beside CPU-bound processes, to find the ones that
fail by chance (a timing test that assumes an idle machine, a race).

    python tools/under_load.py --rounds 20 --busy 1 -- tests/distributed -k comes_back

Each round is one ``python -m pytest -q -p no:cacheprovider ARGS`` while ``--busy`` processes
spin (``while True: pass``). A round that fails keeps its output in ``--logs``; the summary
lists each failing test with the rounds it failed in. Exit 0 when every round passed.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

FAILED = re.compile(r"^(?:FAILED|ERROR) (\S+)", re.MULTILINE)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=20, help="how many rounds (20)")
    parser.add_argument("--busy", type=int, default=1, help="CPU-bound processes beside (1)")
    parser.add_argument("--logs", type=Path, default=Path("under-load-logs"), help="where")
    parser.add_argument("pytest", nargs=argparse.REMAINDER, help="-- then pytest's arguments")
    args = parser.parse_args(argv)
    selection = [a for a in args.pytest if a != "--"] if args.pytest else []
    if args.rounds < 1 or args.busy < 0 or not selection:
        parser.error("give --rounds >= 1, --busy >= 0 and, after --, the tests to run")
    args.logs.mkdir(parents=True, exist_ok=True)
    spinning = [
        subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.busy)
    ]
    failures: dict[str, list[int]] = defaultdict(list)
    broken = 0
    try:
        for round_ in range(1, args.rounds + 1):
            began = time.monotonic()
            done = subprocess.run(
                [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *selection],
                capture_output=True,
                text=True,
            )
            lines = (done.stdout + done.stderr).strip().splitlines()
            last = lines[-1] if lines else "(no output)"
            print(
                f"round {round_}: exit {done.returncode} in {time.monotonic() - began:.0f} s: "
                f"{last}",
                flush=True,
            )
            if done.returncode != 0:
                broken += 1
                log = args.logs / f"round-{round_}.log"
                log.write_text(done.stdout + done.stderr)
                for test in FAILED.findall(done.stdout) or [f"(exit {done.returncode})"]:
                    failures[test].append(round_)
    finally:
        for process in spinning:
            process.kill()
            process.wait()
    print(
        f"{args.rounds - broken} of {args.rounds} rounds passed beside {args.busy} busy process(es)"
    )
    for test, rounds in sorted(failures.items()):
        print(f"  {test}: failed in round(s) {', '.join(map(str, rounds))}")
    return 0 if broken == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
