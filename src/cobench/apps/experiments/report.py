"""A study as one self-contained HTML page: what ``cobench experiment --report`` writes.

A study is the JSON-able dict an experiment produces (its command, its episodes and, per mode,
the policies' summaries, the paired effects against the reference policy, the per-episode
values and one episode's timeline). The page is meant for a paper's supplement, so it must
open anywhere, years later, exactly as written: it loads nothing (no network, no external
CSS, script or font; a Content-Security-Policy forbids every fetch), its figures are inline
SVG drawn by matplotlib on an Agg canvas, and the same study gives the same bytes (matplotlib's
own style rather than the user's, fixed SVG id salts, no dates in the metadata).

Per mode the page shows a heading, the findings, the table (each policy's ``mean [low,
high]`` per metric and, against the reference, the paired difference with its interval and
adjusted p), a forest plot of the paired effects (one panel per metric, as the metrics have
different units), the per-episode distributions and the episode's timeline as a Gantt chart.

The study is read into frozen dataclasses first
(:func:`cobench.apps.experiments.report_model.parse_study`): a missing key or a wrong type is a
``ValueError`` naming the path into the dict (``modes[1].summary.social``), raised before
anything is drawn or written. :mod:`cobench.apps.experiments.report_figures` draws the figures;
this module puts the page together and writes it.
"""

from __future__ import annotations

import html
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cobench.apps.experiments.report_figures import (
    LANE_NAMES,
    distributions_svg,
    forest_svg,
    matplotlib_style,
    timeline_svg,
    with_unit,
)
from cobench.apps.experiments.report_model import (
    SIGNIFICANCE,
    Better,
    Effect,
    Estimate,
    ModeResults,
    Study,
    Timeline,
    parse_study,
)
from cobench.paths import file_in_the_way

REPORT_FILE = "report.html"
"""The file :func:`write_report` writes in its output directory."""

MISSING = "\u2013"
"""What a null value shows as: an en dash."""


# -- numbers as text ------------------------------------------------------------------------


def _decimals(*values: float) -> int:
    """Decimals that give the largest of ``values`` three significant digits (0 to 4)."""
    largest = max(abs(value) for value in values)
    if largest == 0:
        return 2
    return min(4, max(0, 2 - math.floor(math.log10(largest))))


def _fixed(value: float, decimals: int) -> str:
    text = f"{value:.{decimals}f}"
    return f"{0.0:.{decimals}f}" if float(text) == 0 else text  # no "-0.0"


def _interval_text(centre: float, low: float, high: float) -> str:
    """``centre [low, high]``, all three to the same decimals."""
    d = _decimals(centre, low, high)
    return f"{_fixed(centre, d)} [{_fixed(low, d)}, {_fixed(high, d)}]"


def _p_text(p: float) -> str:
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


# -- the page -------------------------------------------------------------------------------

_CSS = """
body { font-family: system-ui, sans-serif; color: #222; max-width: 72rem; margin: 2rem auto;
       padding: 0 1rem; line-height: 1.45; }
h1 { font-size: 1.7rem; } h2 { margin-top: 2.5rem; border-bottom: 1px solid #ccc; }
pre.command { background: #f4f4f4; padding: 0.6rem 0.8rem; overflow-x: auto; }
dl.facts { display: grid; grid-template-columns: max-content auto; gap: 0.1rem 1rem; }
dl.facts dt { font-weight: 600; } dl.facts dd { margin: 0; }
table { border-collapse: collapse; margin: 1rem 0; font-size: 0.9rem; }
caption { caption-side: bottom; text-align: left; color: #555; font-size: 0.85rem;
          padding-top: 0.4rem; }
th, td { border: 1px solid #ddd; padding: 0.3rem 0.55rem; vertical-align: top; }
thead th { background: #f4f4f4; text-align: left; }
tbody th { text-align: left; white-space: nowrap; }
td { font-variant-numeric: tabular-nums; white-space: nowrap; }
.estimate, .effect, .n { display: block; }
.n, .effect, .better, .tag { color: #555; font-size: 0.85em; }
.effect.significant { color: #222; font-weight: 600; }
figure { margin: 1rem 0; } figure svg { max-width: 100%; height: auto; }
figcaption { color: #555; font-size: 0.85rem; }
"""

_CSP = "default-src 'none'; style-src 'unsafe-inline'"
"""Nothing may be fetched: the page is whole as written."""


def _e(text: object) -> str:
    return html.escape(str(text), quote=True)


def _estimate_cell(estimate: Estimate | None, episodes: int) -> str:
    if estimate is None:
        return f'<span class="estimate">{MISSING}</span>'
    text = _interval_text(estimate.mean, estimate.low, estimate.high)
    count = f'<span class="n">n = {estimate.n}</span>' if estimate.n < episodes else ""
    return f'<span class="estimate">{text}</span>{count}'


def _effect_cell(effect: Effect | None) -> str:
    if effect is None:
        return f'<span class="effect">Δ <span class="difference">{MISSING}</span></span>'
    difference = _interval_text(effect.difference, effect.low, effect.high)
    mark, marked = "", ""
    if effect.significant:
        mark, marked = ' <span class="mark">*</span>', " significant"
    return (
        f'<span class="effect{marked}">Δ <span class="difference">{difference}</span>, '
        f'<span class="p">{_p_text(effect.p_adjusted)}</span>{mark}</span>'
    )


def _results_table(results: ModeResults, episodes: int) -> str:
    better = {Better.LOWER: "↓ lower is better", Better.HIGHER: "↑ higher is better"}
    head = "".join(
        f'<th scope="col" data-metric="{_e(m.name)}">{_e(with_unit(m.label, m.unit))}'
        + (f' <span class="better">{better[m.better]}</span>' if m.better else "")
        + "</th>"
        for m in results.metrics
    )
    rows = []
    for policy in results.policies:
        is_reference = policy == results.reference
        cells = []
        for metric in results.metrics:
            cell = _estimate_cell(results.summary[policy][metric.name], episodes)
            if is_reference:
                cell += '<span class="effect">reference</span>'
            else:
                cell += _effect_cell(results.effects[policy][metric.name])
            cells.append(f'<td data-metric="{_e(metric.name)}">{cell}</td>')
        tag = ' <span class="tag">(reference)</span>' if is_reference else ""
        rows.append(
            f'<tr data-policy="{_e(policy)}"><th scope="row">{_e(policy)}{tag}</th>'
            + "".join(cells)
            + "</tr>"
        )
    caption = (
        f"Mean [low, high] of each metric over the episodes with a value (n, when fewer than "
        f"all {episodes}). Δ: {_e(results.reference)} − the policy, paired by episode, "
        f"[low, high], and its adjusted p; * adjusted p &lt; {SIGNIFICANCE:g}. "
        f"{MISSING}: no value."
    )
    return (
        f'<table class="results"><caption>{caption}</caption>'
        f'<thead><tr><th scope="col">policy</th>{head}</tr></thead>'
        f"<tbody>{''.join(rows)}</tbody></table>"
    )


def _participants_table(results: ModeResults) -> str:
    people = results.participants
    if people is None:
        return ""
    rows = "".join(
        f'<tr data-metric="{_e(m.name)}"><th scope="row">{_e(with_unit(m.label, m.unit))}</th>'
        f"<td>{_estimate_cell(people.summary[m.name], people.sessions)}</td></tr>"
        for m in results.metrics
    )
    return (
        f'<h3>People at the browser</h3><table class="participants"><caption>'
        f"{people.sessions} session(s) of participants {_e(', '.join(people.ids))} with the "
        f"paper's planner: their own population (not paired with the simulated people's "
        f'episodes).</caption><thead><tr><th scope="col">metric</th><th scope="col">'
        f"mean [low, high]</th></tr></thead><tbody>{rows}</tbody></table>"
    )


def _activities_table(timeline: Timeline) -> str:
    rows = "".join(
        f"<tr><td>{number}</td><td>{_e(a.agent.value)}</td><td>{_e(LANE_NAMES[a.lane])}</td>"
        f"<td>{_fixed(a.start, 2)}</td><td>{_fixed(a.end, 2)}</td><td>{_e(a.label)}</td></tr>"
        for number, a in enumerate(timeline.activities, 1)
    )
    return (
        "<details><summary>The activities</summary>"
        '<table class="activities"><thead><tr><th scope="col">#</th><th scope="col">agent</th>'
        '<th scope="col">lane</th><th scope="col">start (s)</th><th scope="col">end (s)</th>'
        f'<th scope="col">activity</th></tr></thead><tbody>{rows}</tbody></table></details>'
    )


def _figure(kind: str, svg: str, caption: str) -> str:
    return f'<figure class="{kind}">{svg}<figcaption>{caption}</figcaption></figure>'


def _heading(results: ModeResults) -> str:
    return f"{results.mode.value} mode ({results.scenario})"


def _section(results: ModeResults, index: int, episodes: int) -> str:
    ident = f"mode-{index}"
    parts = [f'<section id="{ident}" data-mode="{_e(results.mode.value)}">']
    parts.append(f"<h2>{_e(_heading(results))}</h2>")
    parts.append(f"<p>Reference policy: <strong>{_e(results.reference)}</strong>.</p>")
    if results.findings:
        items = "".join(f"<li>{_e(finding)}</li>" for finding in results.findings)
        parts.append(f'<h3>Findings</h3><ul class="findings">{items}</ul>')
    parts.append("<h3>Results</h3>" + _results_table(results, episodes))
    parts.append(_participants_table(results))
    if results.compared:  # a study of the reference alone has no paired effects
        parts.append("<h3>Paired effects</h3>")
        forest = forest_svg(results, f"{ident}-forest")
        parts.append(
            _figure(
                "forest",
                forest,
                f"{_e(results.reference)} − each policy, paired by episode, with its interval; "
                f"filled: adjusted p &lt; {SIGNIFICANCE:g}; dashed: no difference.",
            )
        )
    parts.append("<h3>Distributions</h3>")
    distributions = distributions_svg(results, episodes, f"{ident}-distributions")
    parts.append(
        _figure(
            "distributions",
            distributions,
            "Every episode's value (points) over a box plot of them, per policy.",
        )
    )
    parts.append("<h3>Timeline</h3>")
    timeline = results.timeline
    if timeline is None:
        parts.append('<p class="no-timeline">No timeline was recorded.</p>')
    else:
        svg = timeline_svg(timeline, f"{ident}-timeline")
        caption = (
            f"Episode seed {timeline.seed} under {_e(timeline.policy)}: who did what, when "
            "(a number stands for a label too long for its bar; see the activities)."
        )
        parts.append(_figure("timeline", svg, caption) + _activities_table(timeline))
    parts.append("</section>")
    return "\n".join(parts)


def _page(study: Study) -> str:
    contents = "".join(
        f'<li><a href="#mode-{i}">{_e(_heading(results))}</a></li>'
        for i, results in enumerate(study.modes)
    )
    notes = "".join(f"<li>{_e(note)}</li>" for note in study.notes)
    with matplotlib_style():
        sections = [_section(r, i, study.episodes) for i, r in enumerate(study.modes)]
    return "\n".join(
        [
            "<!DOCTYPE html>",
            '<html lang="en">',
            "<head>",
            '<meta charset="utf-8">',
            f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            '<meta name="generator" content="cobench">',
            f"<title>{_e(study.title)}</title>",
            f"<style>{_CSS}</style>",
            "</head>",
            "<body>",
            f"<h1>{_e(study.title)}</h1>",
            '<dl class="facts">'
            f"<dt>episodes</dt><dd>{study.episodes} per policy and mode</dd>"
            f"<dt>seed</dt><dd>{study.seed}</dd>"
            f"<dt>hand</dt><dd>{_e(study.hand)}</dd></dl>",
            f'<p>Produced by:</p><pre class="command"><code>{_e(study.command)}</code></pre>',
            f'<ul class="notes">{notes}</ul>' if notes else "",
            f'<nav><ol class="contents">{contents}</ol></nav>',
            *sections,
            "</body>",
            "</html>",
            "",
        ]
    )


def render_report(study: Mapping[str, Any]) -> str:
    """The HTML page of a study (pure: the same study gives the same text).

    ``study`` is JSON-able: ``title``, ``command`` (shown verbatim), ``episodes``, ``seed``,
    ``hand`` (``model`` | ``tracker``), ``notes`` (strings) and ``modes``, each with ``mode``,
    ``scenario``, ``reference``, ``policies``, ``metrics`` (``name``, ``label``, ``unit``,
    ``better``: ``lower`` | ``higher`` | null), ``summary`` (policy -> metric -> ``mean``,
    ``low``, ``high``, ``n`` or null), ``effects`` (each policy but the reference -> metric ->
    ``difference`` = reference − policy, ``low``, ``high``, ``n``, ``p_value``,
    ``p_adjusted`` or null), ``values`` (policy -> metric -> one number or null per episode),
    ``timeline`` (``policy``, ``seed``, ``horizon``, ``activities``: ``agent``, ``lane``,
    ``start``, ``end``, ``label``; or null) and ``findings`` (strings).

    Raises:
        ValueError: the study is not of that shape (see :func:`parse_study`).
    """
    return _page(parse_study(study))


def _check_out_dir(out_dir: Path) -> None:
    existing = file_in_the_way(out_dir)
    if existing is not None:
        raise ValueError(
            f"out_dir {str(out_dir)!r}: {str(existing)!r} is not a directory; expected a "
            "directory, or a path where one can be created"
        )


def write_report(study: Mapping[str, Any], out_dir: Path) -> Path:
    """Write the study's page to ``out_dir/report.html`` (creating ``out_dir``) and return
    its path. The page is rendered in full before anything is written, and written through
    a temporary file, so bad input or a failure leaves no file and no partial page.

    Raises:
        ValueError: the study is not of the shape :func:`render_report` documents, or
            ``out_dir`` is (or lies under) a file.
    """
    _check_out_dir(out_dir)
    text = render_report(study)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / REPORT_FILE
    partial = out_dir / f".{REPORT_FILE}.partial"
    try:
        partial.write_text(text, encoding="utf-8", newline="\n")
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    return path
