"""Compare one cell of two experiment folders played on the same episodes, paired by episode:
the same people and tables under another condition (``--people projection`` against the
default, say), which one study cannot hold.

    python tools/paired_folders.py A B --mode peer --cell social

For every measure of the mode it prints both means, the paired difference (A − B) with its
95 % bootstrap interval, the raw and the Holm-adjusted Wilcoxon p-value
(``cobench.apps.experiments.statistics.compare``), and how many episodes differ at all.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from cobench.apps.experiments.measures import measures_of, values_of
from cobench.apps.experiments.statistics import compare
from cobench.apps.experiments.studies import Cell
from cobench.planning import Mode
from cobench.scenarios.config import Policy


def episodes(folder: Path, cell: Cell) -> dict[str, dict[str, Any]]:
    """The stored results of ``cell`` in ``folder``'s ``episodes/``, by file name."""
    prefix = cell.key(0)[: -len("0000")]
    return {
        path.name: json.loads(path.read_text(encoding="utf-8"))["result"]
        for path in sorted((folder / "episodes").glob(f"{prefix}*.json"))
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path, help="the first experiment folder")
    parser.add_argument("b", type=Path, help="the second, played on the same episodes")
    parser.add_argument("--mode", required=True, choices=[m.value for m in Mode])
    parser.add_argument("--cell", default="social", help="the policy (default social)")
    args = parser.parse_args(argv)
    cell = Cell(Mode(args.mode), Policy(args.cell))
    a, b = episodes(args.a, cell), episodes(args.b, cell)
    keys = sorted(set(a) & set(b))
    if not keys:
        print(f"no episodes of {cell.key(0)[:-5]} in both folders", file=sys.stderr)
        return 2
    measures = measures_of(cell.mode)
    rows = {name: [found[k]["metrics"] for k in keys] for name, found in (("a", a), ("b", b))}
    values = {name: {m.name: values_of(rows[name], m.name) for m in measures} for name in rows}
    comparison = compare(values, "a", np.random.default_rng(0)).to_dict()
    differ = sum(a[k]["events"] != b[k]["events"] for k in keys)
    print(f"{cell.mode.value} {cell.name}: {len(keys)} paired episodes, {differ} differ at all")
    print(f"{'measure':20} {'A':>9} {'B':>9} {'A - B':>9} {'interval':>20} {'p':>7} {'p_adj':>7}")
    for measure in measures:
        mean_a = comparison["summary"]["a"][measure.name]
        mean_b = comparison["summary"]["b"][measure.name]
        effect = comparison["effects"]["b"].get(measure.name)
        if mean_a is None or mean_b is None or effect is None:
            continue
        interval = f"[{effect['low']:+.3g}, {effect['high']:+.3g}]"
        print(
            f"{measure.label:20} {mean_a['mean']:9.3g} {mean_b['mean']:9.3g} "
            f"{effect['difference']:+9.3g} {interval:>20} {effect['p_value']:7.3g} "
            f"{effect['p_adjusted']:7.3g}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
