"""The report's figures, drawn by matplotlib on an Agg canvas and inlined as SVG: per mode a
forest plot of the paired effects (one panel per metric, as the metrics have different
units), the per-episode distributions, and one episode's timeline as a Gantt chart.

The same study gives the same bytes: matplotlib's own style rather than the user's, fixed SVG
id salts, no dates in the metadata.
"""

from __future__ import annotations

import html
import io
import math
import re
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from cobench.apps.experiments.report_model import (
    Agent,
    Better,
    Lane,
    Metric,
    ModeResults,
    Timeline,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def with_unit(text: str, unit: str) -> str:
    """``text (unit)``, or ``text`` alone without a unit: how a label is shown."""
    return f"{text} ({unit})" if unit else text


_AGENT_COLOURS = {Agent.HUMAN: "#dd8452", Agent.ROBOT: "#4c72b0"}
_LABEL_COLOURS = {Agent.HUMAN: "black", Agent.ROBOT: "white"}
LANE_NAMES = {Lane.HUMAN: "human", Lane.LEFT_ARM: "left arm", Lane.RIGHT_ARM: "right arm"}
"""How the timeline's lanes are named, in the chart and in the page's table."""
_SVG_METADATA: dict[str, Any] = {"Date": None, "Creator": None, "Format": None, "Type": None}
"""No date, no matplotlib version: the same study gives the same bytes."""

_TAG = re.compile(r"<[^>]+>")
_ID = re.compile(r'\bid="([^"]+)"')
_REFERENCE = re.compile(r'(\bid="|url\(#|href="#)([^")]+)')
_NAMESPACE = re.compile(r'\s+xmlns(?::\w+)?="[^"]*"')


@contextmanager
def matplotlib_style() -> Iterator[None]:
    """matplotlib's own defaults (not the user's matplotlibrc), text kept as SVG text."""
    import matplotlib
    import matplotlib.style

    with matplotlib.style.context("default"), matplotlib.rc_context({"svg.fonttype": "none"}):
        yield


def _new_figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # A bare Figure on an Agg canvas: nothing registered with pyplot, no backend switched.
    figure = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _inline_svg(figure: Figure, ident: str, description: str) -> str:
    """The figure as an ``<svg>`` element to put in HTML: no XML prolog, no namespace URLs
    (HTML's parser knows SVG), every id prefixed with ``ident`` so that the page's figures
    do not share ids, and a label for screen readers."""
    import matplotlib

    buffer = io.StringIO()
    with matplotlib.rc_context({"svg.hashsalt": ident}):
        figure.savefig(buffer, format="svg", metadata=_SVG_METADATA)
    text = buffer.getvalue()
    svg = text[text.index("<svg") :].strip()
    ids = set(_ID.findall(svg))

    def prefix(match: re.Match[str]) -> str:
        return f"{match[1]}{ident}-{match[2]}" if match[2] in ids else match[0]

    svg = _TAG.sub(lambda tag: _REFERENCE.sub(prefix, tag[0]), svg)
    opening = svg.index(">")
    attributes = _NAMESPACE.sub("", svg[4:opening])
    label = html.escape(description, quote=True)
    return f'<svg role="img" aria-label="{label}"{attributes}{svg[opening:]}'


def _policy_colour(results: ModeResults, policy: str) -> str:
    return f"C{results.policies.index(policy) % 10}"


def _panels(figure: Figure, count: int) -> list[Axes]:
    """``count`` axes in a grid of up to three columns."""
    columns = min(3, count)
    rows = math.ceil(count / columns)
    grid: list[Axes] = figure.subplots(rows, columns, squeeze=False).ravel().tolist()
    for spare in grid[count:]:
        spare.remove()
    return grid[:count]


def _no_data(ax: Axes, xy: tuple[float, float], coordinates: tuple[str, str]) -> None:
    ax.annotate("no data", xy, xycoords=coordinates, ha="center", va="center", color="0.45")


def _forest_panel(ax: Axes, results: ModeResults, metric: Metric) -> None:
    compared = results.compared
    ends = [0.0]
    for row, policy in enumerate(compared):
        effect = results.effects[policy][metric.name]
        if effect is None:
            _no_data(ax, (0.5, -row), ("axes fraction", "data"))
            continue
        colour = _policy_colour(results, policy)
        ax.plot([effect.low, effect.high], [-row, -row], color=colour, lw=1.6, marker="|", ms=8)
        face = colour if effect.significant else "white"
        ax.plot([effect.difference], [-row], "o", color=colour, mfc=face, ms=7, zorder=3)
        ends += [effect.low, effect.high]
    low, high = min(ends), max(ends)
    pad = 0.08 * (high - low) if high > low else 1.0
    ax.set_xlim(low - pad, high + pad)
    ax.axvline(0.0, color="0.3", lw=0.8, ls="--")
    ax.set_ylim(-len(compared) + 0.5, 0.5)
    ax.set_yticks([-row for row in range(len(compared))], labels=compared, parse_math=False)
    ax.set_title(metric.label, parse_math=False)
    xlabel = with_unit(f"{results.reference} − policy", metric.unit)
    if metric.better is Better.LOWER:
        xlabel += f"\n← {results.reference} better"
    elif metric.better is Better.HIGHER:
        xlabel += f"\n{results.reference} better →"
    ax.set_xlabel(xlabel, parse_math=False)
    ax.grid(axis="x", alpha=0.3)


def forest_svg(results: ModeResults, ident: str) -> str:
    """The paired effects of one mode: a panel per metric, each compared policy a point (filled
    when its effect is :attr:`~cobench.apps.experiments.report_model.Effect.significant`) with
    its interval, and the zero line."""
    rows = math.ceil(len(results.metrics) / 3)
    height = rows * (0.4 * len(results.compared) + 1.6)
    figure = _new_figure(3.6 * min(3, len(results.metrics)), height)
    for ax, metric in zip(_panels(figure, len(results.metrics)), results.metrics, strict=True):
        _forest_panel(ax, results, metric)
    description = f"Forest plot: {results.reference} minus each policy, paired by episode."
    return _inline_svg(figure, ident, description)


def _distribution_panel(ax: Axes, results: ModeResults, metric: Metric, episodes: int) -> None:
    import numpy as np

    ticks = []
    for x, policy in enumerate(results.policies):
        data = [v for v in results.values[policy][metric.name] if v is not None]
        ticks.append(policy if len(data) == episodes else f"{policy}\n(n = {len(data)})")
        if not data:
            _no_data(ax, (x, 0.5), ("data", "axes fraction"))
            continue
        colour = _policy_colour(results, policy)
        ax.boxplot(
            [data],
            positions=[x],
            widths=0.55,
            showfliers=False,
            manage_ticks=False,
            medianprops={"color": colour, "linewidth": 1.6},
        )
        spread = np.linspace(-0.18, 0.18, len(data)) if len(data) > 1 else np.zeros(1)
        ax.scatter(x + spread, data, s=10, color=colour, alpha=0.7, zorder=3, linewidths=0)
    ax.set_xlim(-0.6, len(results.policies) - 0.4)
    rotation = 30 if len(results.policies) > 4 else 0
    ax.set_xticks(range(len(ticks)), labels=ticks, parse_math=False, rotation=rotation)
    ax.set_title(metric.label, parse_math=False)
    ax.set_ylabel(with_unit(metric.label, metric.unit), parse_math=False)
    ax.grid(axis="y", alpha=0.3)


def distributions_svg(results: ModeResults, episodes: int, ident: str) -> str:
    """Every episode's value per policy and metric: a box plot under the points, one panel per
    metric; a policy with values in fewer than ``episodes`` episodes shows its ``n``."""
    rows = math.ceil(len(results.metrics) / 3)
    figure = _new_figure(3.8 * min(3, len(results.metrics)), 3.2 * rows)
    for ax, metric in zip(_panels(figure, len(results.metrics)), results.metrics, strict=True):
        _distribution_panel(ax, results, metric, episodes)
    description = "Distributions: every episode's value of each metric, per policy."
    return _inline_svg(figure, ident, description)


def timeline_svg(timeline: Timeline, ident: str) -> str:
    """The episode as a Gantt chart: a lane per :class:`Lane`, a bar per activity coloured by
    its agent; a label too long for its bar is replaced by the activity's number (the page's
    activity table gives every label)."""
    from matplotlib.patches import Patch

    figure = _new_figure(9.0, 2.6)
    ax = figure.add_subplot()
    lanes = list(Lane)
    texts = []
    for number, activity in enumerate(timeline.activities, 1):
        y = len(lanes) - 1 - lanes.index(activity.lane)
        width = activity.end - activity.start
        colour = _AGENT_COLOURS[activity.agent]
        ax.barh(y, width, left=activity.start, height=0.6, color=colour, edgecolor="white")
        middle = activity.start + width / 2
        text = ax.text(
            middle,
            y,
            activity.label,
            ha="center",
            va="center",
            fontsize=7,
            color=_LABEL_COLOURS[activity.agent],
            parse_math=False,
        )
        texts.append((text, activity, str(number)))
    ax.set_xlim(0.0, timeline.horizon)
    ax.set_ylim(-0.6, len(lanes) - 0.4)
    ax.set_yticks(range(len(lanes)), labels=[LANE_NAMES[lane] for lane in reversed(lanes)])
    ax.set_xlabel("time (s)")
    ax.set_title(f"{timeline.policy}, episode seed {timeline.seed}", parse_math=False)
    ax.legend(
        handles=[Patch(color=c, label=agent.value) for agent, c in _AGENT_COLOURS.items()],
        loc="upper left",
        bbox_to_anchor=(1.0, 1.0),
        frameon=False,
    )
    ax.grid(axis="x", alpha=0.3)
    figure.draw_without_rendering()  # lay out, so that the labels' widths can be measured
    renderer = figure.canvas.get_renderer()  # type: ignore[attr-defined]
    for text, activity, key in texts:
        left, right = (ax.transData.transform((t, 0.0))[0] for t in (activity.start, activity.end))
        if text.get_window_extent(renderer).width > right - left - 2:
            text.set_text(key)
    description = f"Timeline of episode seed {timeline.seed} under {timeline.policy}."
    return _inline_svg(figure, ident, description)
