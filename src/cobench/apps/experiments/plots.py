"""Plots of an experiment: one PNG per metric, the policies side by side.

Each figure shows, per policy, every episode's value as a point (so a reader sees the spread
and the outliers, not only a summary) over a box plot (continuous metrics) or a bar of the
mean (counts). matplotlib is imported lazily, so importing this module costs nothing, and
figures are drawn on an Agg canvas, so plotting works without a display.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from cobench.scenarios.config import EpisodeMetrics

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

PlotKind = Literal["box", "bar"]
"""``box``: a box plot per policy (continuous metrics); ``bar``: the mean as a bar (counts)."""

_POINT_SPREAD = 0.25
"""Half the width (in x units, one policy per unit) over which an episode's points spread."""


def _new_figure() -> tuple[Figure, Axes]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # A bare Figure on an Agg canvas rather than pyplot with ``matplotlib.use("Agg")``: no
    # global backend switch (a caller's interactive session keeps its own), nothing registered
    # in pyplot's figure manager, so nothing to close and nothing leaks between calls.
    figure = Figure(figsize=(6.0, 4.5), dpi=100)
    FigureCanvasAgg(figure)
    return figure, figure.add_subplot()


def _spread(count: int) -> list[float]:
    """Deterministic x offsets for ``count`` points, so the same data gives the same image."""
    if count <= 1:
        return [0.0] * count
    step = 2 * _POINT_SPREAD / (count - 1)
    return [-_POINT_SPREAD + i * step for i in range(count)]


def _draw_policy(ax: Axes, x: float, values: Sequence[float], kind: PlotKind) -> None:
    if not values:
        ax.annotate("no data", (x, 0.5), xycoords=("data", "axes fraction"), ha="center")
        return
    if kind == "box":
        ax.boxplot([list(values)], positions=[x], widths=0.5, showfliers=False)
    else:
        ax.bar([x], [sum(values) / len(values)], width=0.6, alpha=0.35, color="tab:blue")
    offsets = _spread(len(values))
    ax.scatter([x + dx for dx in offsets], list(values), s=14, color="black", alpha=0.7, zorder=3)


def policy_comparison(
    path: Path,
    series: Mapping[str, Sequence[float]],
    *,
    title: str,
    ylabel: str,
    kind: PlotKind = "box",
    labels: Mapping[str, str] | None = None,
) -> Path:
    """Write one PNG comparing the policies on one metric.

    Args:
        path: the PNG to write (its directory must exist).
        series: policy name -> the per-episode values (in plot order, left to right); a
            policy with no values (e.g. no episode completed) is marked "no data".
        title: the figure's title.
        ylabel: the y axis label, with its unit.
        kind: ``box`` or ``bar`` (see :data:`PlotKind`).
        labels: policy name -> tick label (default: the name).

    Returns:
        ``path``.
    """
    if kind not in ("box", "bar"):
        raise ValueError(f"kind must be 'box' or 'bar', got {kind!r}")
    figure, ax = _new_figure()
    names = list(series)
    for x, name in enumerate(names):
        _draw_policy(ax, float(x), series[name], kind)
    ticks = [(labels or {}).get(name, name) for name in names]
    ax.set_xticks(range(len(names)), ticks)
    ax.set_xlim(-0.6, len(names) - 0.4)
    ax.set_xlabel("policy")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    figure.tight_layout()
    # No metadata: the same data gives the same bytes.
    figure.savefig(path, format="png", metadata={"Software": None})
    return path


@dataclass(frozen=True, slots=True)
class MetricPlot:
    """How one metric is plotted.

    Attributes:
        file: the PNG's name.
        metric: the :class:`EpisodeMetrics` field.
        name: the metric in the title.
        ylabel: the y axis label, with its unit.
        kind: see :data:`PlotKind`.
    """

    file: str
    metric: str
    name: str
    ylabel: str
    kind: PlotKind


METRIC_PLOTS: tuple[MetricPlot, ...] = (
    MetricPlot(
        "completion_time.png",
        "completion_time",
        "completion time",
        "time to complete the task (sim s)",
        "box",
    ),
    MetricPlot("conflicts.png", "conflicts", "conflicts", "conflicts per episode (count)", "bar"),
    MetricPlot("aborts.png", "aborts", "aborts", "aborted roles per episode (count)", "bar"),
    MetricPlot("idle_time.png", "idle_time", "robot idle time", "robot idle time (sim s)", "box"),
    MetricPlot(
        "min_separation.png",
        "min_separation",
        "minimum separation",
        "closest hand to moving arm (m)",
        "box",
    ),
)
"""The experiment's plots: one PNG per metric."""


def _values(metrics: Sequence[EpisodeMetrics], metric: str) -> list[float]:
    """The finite values of one metric (not-completed episodes have no completion time,
    episodes in which no arm moved an infinite separation: both are left out)."""
    values = (getattr(m, metric) for m in metrics)
    return [float(v) for v in values if v is not None and math.isfinite(v)]


def _label(policy: str, shown: int, episodes: int) -> str:
    """The policy, and how many of its episodes have a value when some were left out."""
    return policy if shown == episodes else f"{policy}\n(n = {shown} of {episodes})"


def experiment_plots(
    out_dir: Path, *, mode: str, scenario: str, metrics: Mapping[str, Sequence[EpisodeMetrics]]
) -> list[Path]:
    """Write every plot in :data:`METRIC_PLOTS` into ``out_dir`` (which must exist).

    Args:
        out_dir: where to write.
        mode, scenario: named in the titles.
        metrics: policy name -> its episodes' metrics, in plot order; every policy has the
            same episodes.

    Returns:
        The PNGs written, in :data:`METRIC_PLOTS` order.
    """
    episodes = max((len(m) for m in metrics.values()), default=0)
    written = []
    for plot in METRIC_PLOTS:
        series = {policy: _values(ms, plot.metric) for policy, ms in metrics.items()}
        labels = {
            policy: _label(policy, len(series[policy]), len(ms)) for policy, ms in metrics.items()
        }
        title = f"{mode} mode ({scenario}), {episodes} episodes: {plot.name}"
        written.append(
            policy_comparison(
                out_dir / plot.file,
                series,
                title=title,
                ylabel=plot.ylabel,
                kind=plot.kind,
                labels=labels,
            )
        )
    return written
