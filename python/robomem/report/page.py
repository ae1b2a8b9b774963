"""The report's page, ``index.html``: one self-contained HTML file (plotly.js inline, in
one ``<script id="plotly-js">``), with each group's figures and tables, the analysis
section and the timings."""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from robomem.report.groups import Group
from robomem.report.model import ClusterRow, GroupReport, RecallRow
from robomem.report.style import cluster_hue, rgb

if TYPE_CHECKING:
    from robomem.report.analysis import Analysis

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0 auto;
       max-width: 1280px; padding: 0 1.2em 3em; color: #222; }
h1 { margin-bottom: 0.2em; } h2 { margin-top: 1.8em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: right;
         vertical-align: top; }
th { background: #f3f3f3; } td.text, th.text { text-align: left; }
.note { color: #555; font-size: 0.92em; } .ok { color: #1a7f37; } .warn { color: #b35900; }
code { background: #f3f3f3; padding: 0 0.25em; } .ids { font-size: 0.8em; color: #555; }
"""


def _td(value: Any, text: str | None = None, cls: str = "") -> str:
    shown = html.escape(text if text is not None else str(value))
    data = "" if value is None else f' data-value="{html.escape(repr(value), quote=True)}"'
    klass = f' class="{cls}"' if cls else ""
    return f"<td{klass}{data}>{shown}</td>"


def _ordinal(k: int | None) -> str:
    """``1st``, ``2nd``, ``3rd``, ``4th``, … ``11th``, ``21st``."""
    if k is None:
        return "k-th"
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"{k}{suffix}"


def _fmt(value: float | None, digits: int = 4) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _cluster_table(rows: Sequence[ClusterRow], number: int) -> str:
    head = (
        "<tr><th>motion</th><th>cluster</th><th>robot</th><th>members</th><th>found</th>"
        "<th>success rate</th><th>Δ (m)</th><th>points</th><th>duration (s)</th>"
        "<th>tube radius mean (m)</th><th>tube radius max (m)</th><th>std mean (m)</th>"
        "<th class='text'>method</th><th class='text'>from</th>"
        "<th class='text'>member ids</th></tr>"
    )
    body = []
    for r in rows:
        hue = rgb(cluster_hue(r.cluster))
        body.append(
            f"<tr data-motion-id='{r.motion_id}'>"
            f"<td data-value='{r.motion_id}'><span style='color:{hue}'>■</span> {r.motion_id}</td>"
            + _td(r.cluster)
            + _td(r.robot, r.robot or "–", "text")
            + _td(r.n_members)
            + _td(r.resolved)
            + _td(r.success_rate, "–" if r.success_rate is None else f"{r.success_rate:.0%}")
            + _td(r.delta, _fmt(r.delta))
            + _td(r.n_points)
            + _td(r.duration, _fmt(r.duration, 2))
            + _td(r.tube_mean, _fmt(r.tube_mean))
            + _td(r.tube_max, _fmt(r.tube_max))
            + _td(r.std_mean, _fmt(r.std_mean))
            + _td(r.method, cls="text")
            + _td(None, ", ".join(f"{k} {v}" for k, v in r.experiments.items()) or "–", "text")
            + f"<td class='text ids'>{html.escape(', '.join(r.member_ids))}</td></tr>"
        )
    return f"<table class='clusters' id='clusters-{number}'>{head}{''.join(body)}</table>"


def _recall_table(rows: Sequence[RecallRow], number: int, eps_delta: float) -> str:
    head = (
        "<tr><th>#</th><th class='text'>task</th><th>start</th><th>goal</th><th>Δ (m)</th>"
        "<th>candidates</th><th>best motion</th><th>score (m)</th><th>|Δ − Δ'| (m)</th>"
        "<th>max shift (m)</th><th>DTW to what the robot did: stored → adapted</th></tr>"
    )
    body = []
    for n, r in enumerate(rows, 1):
        point = "({:.3f}, {:.3f}, {:.3f})"
        dtw_text = (
            "–"
            if r.dtw_before is None or r.dtw_after is None
            else f"{r.dtw_before:.3f} → {r.dtw_after:.3f}"
        )
        body.append(
            "<tr>"
            + _td(n)
            + _td(r.label, cls="text")
            + _td(None, point.format(*r.start))
            + _td(None, point.format(*r.goal))
            + _td(r.delta, _fmt(r.delta))
            + _td(r.candidates)
            + _td(r.motion_id, "none within eps" if r.motion_id is None else str(r.motion_id))
            + _td(r.score, _fmt(r.score))
            + _td(r.delta_difference, _fmt(r.delta_difference))
            + _td(r.max_shift, _fmt(r.max_shift))
            + _td(None, dtw_text)
            + "</tr>"
        )
    note = (
        f"<p class='note'>Candidates: stored motions with |Δ − Δ'| ≤ {eps_delta} m, ranked by "
        "|s' − start| + |e' − goal|; the best is adapted (robomem.recall.adapt, the plain "
        "blend). DTW is exact multivariate DTW on positions (m).</p>"
    )
    return f"<table class='recall' id='recall-table-{number}'>{head}{''.join(body)}</table>{note}"


def _timings_table(stages: Sequence[tuple[str, float, str]]) -> str:
    rows = "".join(
        "<tr>" + _td(s, cls="text") + _td(t, f"{t:.3f}") + _td(by, cls="text") + "</tr>"
        for s, t, by in stages
    )
    return (
        "<table id='timings-table'><tr><th class='text'>stage</th><th>seconds</th>"
        f"<th class='text'>measured by</th></tr>{rows}</table>"
    )


def _figure_html(fig: Any, div_id: str) -> str:
    import plotly.io as pio

    return cast(
        str,
        pio.to_html(
            fig,
            full_html=False,
            include_plotlyjs=False,
            include_mathjax=False,
            div_id=div_id,
            config={"displaylogo": False, "responsive": True},
        ),
    )


def _plotly_js() -> str:
    from plotly.offline import get_plotlyjs

    return cast(str, get_plotlyjs())


def render_page(
    title: str,
    created: str,
    episodes: str,
    kb: str,
    settings: Mapping[str, Any],
    groups: Sequence[Group],
    reports: Sequence[GroupReport],
    figures: Mapping[str, Any],
    stages: Sequence[tuple[str, float, str]],
    pngs: Mapping[str, Path],
    eps_delta: float,
    section: Analysis | None = None,
) -> str:
    e = html.escape
    parts = [
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>",
        f"<title>{e(title)}</title>",
        "<meta name='viewport' content='width=device-width, initial-scale=1'>",
        f"<style>{_CSS}</style>",
        # plotly.js, whole and inline: the page needs nothing from anywhere else.
        f'<script id="plotly-js" type="text/javascript">{_plotly_js()}</script>',
        "</head><body>",
        f"<h1>{e(title)}</h1>",
        f"<p class='note'>Episodes <code>{e(episodes)}</code>, motion KB <code>{e(kb)}</code>; "
        f"clustering settings: {e(str(settings['clusterer']))}, min_cluster_size "
        f"{settings['min_cluster_size']}, learned from outcome "
        f"<code>{e(str(settings['outcome']))}</code>; written {e(created)}.</p>",
    ]
    total = sum(len(g.clusters) for g in reports)
    parts.append(
        "<p>"
        + ", ".join(
            f"{g.task}: {g.frame} in {g.reference}: {g.episodes} episodes, {g.learned_from} "
            f"learned from, {len(g.clusters)} stored motions, {len(g.noise)} noise, "
            f"{g.held_out} not learned from"
            for g in reports
        )
        + f". {total} stored motions in all.</p>"
    )
    for g, r in zip(groups, reports, strict=True):
        n = g.number
        parts.append(f"<h2 id='group-{n}'>{n}. {e(g.task)}: {e(g.frame)} in {e(g.reference)}</h2>")
        parts.append(_figure_html(figures[f"{n}-trajectories"], f"trajectories-{n}"))
        parts.append(
            "<p class='note'>Each episode goes from light (its start) to dark (its end), in its "
            "cluster's colour; noise is grey, the episodes not learned from are dashed red. "
            "Thick lines are the stored stereotypes, each inside its tube (radius "
            "<code>tube_radius</code>: the distance within which the given share of the "
            "members lie at that point). Click a legend entry to hide or show it.</p>"
        )
        parts.append("<h3>Clusters (stored motions)</h3>")
        parts.append(_cluster_table(r.clusters, n))
        cls = "ok" if r.agrees else "warn"
        parts.append(f"<p class='{cls}'>{e(r.agreement)}</p>")
        if r.unresolved:
            parts.append(
                f"<p class='warn'>{len(r.unresolved)} member ids found in no episode of the "
                f"store: {e(', '.join(r.unresolved))}</p>"
            )
        parts.append("<h3>Clustering</h3>")
        if f"{n}-clustering" in figures:
            parts.append(_figure_html(figures[f"{n}-clustering"], f"clustering-{n}"))
            if r.eps is not None:
                parts.append(
                    f"<p class='note'>DBSCAN at eps = {r.eps:.4g} (suggest_eps with "
                    f"min_samples {g.min_cluster_size}, as robomem learn), over the "
                    f"sorted distances of each episode to its {_ordinal(r.k)} nearest other.</p>"
                )
            else:
                parts.append(
                    "<p class='note'>HDBSCAN (min_samples = min_cluster_size): the core "
                    "distance of an episode is its DTW distance to its "
                    f"{_ordinal(r.k)} nearest other (left, sorted); HDBSCAN condenses the "
                    "single-linkage tree of mutual reachability distances "
                    "max(core(a), core(b), DTW(a, b)) (right) into clusters of at least "
                    "min_cluster_size episodes.</p>"
                )
        else:
            parts.append(f"<p class='note'>{e(r.agreement)}</p>")
        parts.append("<h3>Recall</h3>")
        if r.recall:
            parts.append(_recall_table(r.recall, n, eps_delta))
            parts.append(_figure_html(figures[f"{n}-recall"], f"recall-{n}"))
        else:
            parts.append("<p class='note'>No recall task (no held-out episode moved).</p>")
    if section is not None:
        parts.append(section.html(_figure_html))
    parts.append("<h2 id='timings'>Timings</h2>")
    parts.append(_timings_table(stages))
    parts.append(_figure_html(figures["timings"], "timings-figure"))
    parts.append(
        "<p class='note'>The same figures as PNG files beside this page: "
        + ", ".join(f"<code>{e(p.name)}</code>" for p in pngs.values())
        + "; every number of this page in <code>report.json</code>.</p>"
    )
    parts.append("</body></html>\n")
    return "\n".join(parts)
