"""A top-down text view of the table with the social force field, for terminals.

Like the paper's Fig. 2: force intensity in blue (shading characters without colour), the
hand as a red square, named landmarks as letters. Pure: ``render`` returns a string.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from cobench.socialforce import Ellipse

TABLE_SIZE = (1.83, 0.762)
"""Table top (x, y) in metres; the world origin is its centre (docs/design.md §6)."""

_SHADES = " .:-=+*#%@"


def render(
    ellipses: Sequence[Ellipse],
    hand: ArrayLike | None,
    landmarks: Mapping[str, ArrayLike] | None = None,
    columns: int = 92,
    color: bool = False,
) -> str:
    """Render the table ``columns`` characters wide (two rows per character cell)."""
    width, depth = TABLE_SIZE
    resolution = width / columns
    rows = max(1, round(depth / resolution / 2)) * 2
    origin = (-width / 2, -depth / 2)
    field = np.zeros((rows, columns))
    for ellipse in ellipses:
        np.maximum(field, ellipse.rasterize(origin, resolution, (rows, columns)), out=field)
    # Terminal cells are about twice as tall as wide: merge row pairs, far side (+y) on top.
    cells = np.maximum(field[0::2], field[1::2])[::-1]
    marks: dict[tuple[int, int], str] = {}
    for name, point in (landmarks or {}).items():
        marks[_cell(point, origin, resolution, cells.shape)] = name[0].upper()
    if hand is not None:
        marks[_cell(hand, origin, resolution, cells.shape)] = "H"
    lines = ["+" + "-" * columns + "+"]
    for i, row in enumerate(cells):
        chars = []
        for j, value in enumerate(row):
            mark = marks.get((i, j))
            chars.append(_paint(value, mark, color))
        lines.append("|" + "".join(chars) + "|")
    lines.append("+" + "-" * columns + "+")
    return "\n".join(lines)


def _cell(
    point: ArrayLike, origin: tuple[float, float], resolution: float, shape: tuple[int, ...]
) -> tuple[int, int]:
    x, y = (float(v) for v in np.asarray(point, dtype=float)[:2])
    j = int((x - origin[0]) / resolution)
    i = shape[0] - 1 - int((y - origin[1]) / (2 * resolution))
    return min(max(i, 0), shape[0] - 1), min(max(j, 0), shape[1] - 1)


def _paint(value: float, mark: str | None, color: bool) -> str:
    if not color:
        if mark is not None:
            return mark
        return _SHADES[min(len(_SHADES) - 1, int(value * len(_SHADES)))]
    blue = round(255 * value)
    if mark == "H":
        return "\x1b[48;2;220;0;0m\x1b[97mH\x1b[0m"
    text = mark if mark is not None else " "
    return f"\x1b[48;2;0;0;{blue}m\x1b[97m{text}\x1b[0m"
