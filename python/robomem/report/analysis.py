"""The report's analysis section: outcomes, failure clusters and where objects are.

:func:`build_analysis` computes what the section shows, from the episodes of the report
and, when given, the task logs they came from (the "memories"):

* the tasks grouped by outcome (:func:`robomem.analysis.outcomes.group_outcomes`);
* per group of episodes (task kind, frame, reference), every motion clustered with its
  outcome (:func:`robomem.analysis.outcomes.motion_outcomes`: all episodes that moved,
  succeeded or not), each cluster's success rate with its Wilson interval, the
  stereotypical bad motions (the failed attempts clustered and averaged on their own) and
  the comparison of failing and succeeding clusters;
* from the memories, the sightings map: every sighting in the world frame, the search
  areas of each kind (density clusters of the stays, ranked best first as
  :func:`robomem.analysis.locations.areas` ranks them) and which objects are seen together
  (:func:`robomem.analysis.locations.companions`).

Its figures are plotly figures for the page and matplotlib PNG twins; :class:`Analysis`
renders its HTML and gives every number as plain JSON. When the memories hold no pose
(the real KnowRob logs), the section says so instead of drawing a map.
"""

from __future__ import annotations

import html
import os
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from robomem.model import Trajectory
from robomem.report.style import (
    GREY,
    INCHES,
    PALETTE,
    RED,
    line3d,
    mpl_colour,
    mpl_figure,
    rgb,
    save_png,
)

if TYPE_CHECKING:
    from robomem.analysis.locations import Area, CoOccurrence, Memories
    from robomem.analysis.outcomes import MotionCluster, MotionOutcomes, OutcomeTable

__all__ = ["Analysis", "KindAreas", "build_analysis"]

_GOOD = PALETTE[2]
_BAD = RED
_NEUTRAL = PALETTE[0]
_VERDICT_COLOUR = {"below": _BAD, "above": _GOOD, "within": _NEUTRAL}
# Colours of the object kinds on the sightings map.
_KIND_PALETTE = ((31, 119, 180), (255, 127, 14), (148, 103, 189), (140, 86, 75), (23, 190, 207))


@dataclass(frozen=True)
class KindAreas:
    """The search areas of one object kind, best first.

    Attributes
    ----------
    kind : str
    areas : tuple of Area
    sightings : int
        Raw sightings of the kind in the world frame.
    """

    kind: str
    areas: tuple[Area, ...]
    sightings: int


@dataclass
class Analysis:
    """What the analysis section shows (see the module docstring).

    Attributes
    ----------
    outcomes : OutcomeTable
    motions : list of MotionOutcomes
        One per group of episodes that could be clustered.
    numbers : list of int
        The report's group number of each of ``motions``.
    motion_notes : list of str
        Groups that could not be clustered, and why.
    memories : Memories or None
    locations : list of KindAreas
    co_occurrence : CoOccurrence or None
    location_note : str or None
        Why there is no sightings map (no memories given, or no pose in them).
    figures : dict of str to plotly Figure
    pngs : dict of str to Path
    """

    outcomes: OutcomeTable
    motions: list[MotionOutcomes] = field(default_factory=list)
    numbers: list[int] = field(default_factory=list)
    motion_notes: list[str] = field(default_factory=list)
    memories: Memories | None = None
    locations: list[KindAreas] = field(default_factory=list)
    co_occurrence: CoOccurrence | None = None
    location_note: str | None = None
    figures: dict[str, Any] = field(default_factory=dict)
    pngs: dict[str, Path] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Every number of the section as plain JSON values."""
        locations: dict[str, Any] = {"note": self.location_note, "kinds": []}
        if self.memories is not None:
            locations["sources"] = list(self.memories.sources)
            locations["sightings"] = len(self.memories.sightings)
        for k in self.locations:
            locations["kinds"].append(
                {
                    "kind": k.kind,
                    "sightings": k.sightings,
                    "areas": [_area_dict(a, rank) for rank, a in enumerate(k.areas, 1)],
                }
            )
        if self.co_occurrence is not None:
            locations["companions"] = [
                {
                    "a": p.a,
                    "b": p.b,
                    "together": p.together,
                    "scenes_a": p.scenes_a,
                    "scenes_b": p.scenes_b,
                    "strength": p.strength,
                }
                for p in self.co_occurrence.pairs
            ]
        return {
            "outcomes": self.outcomes.to_dict(),
            "motions": [m.to_dict() for m in self.motions],
            "motion_notes": list(self.motion_notes),
            "locations": locations,
        }

    def html(self, figure_html: Any) -> str:
        """The section's HTML; ``figure_html(fig, div_id)`` embeds a plotly figure."""
        e = html.escape
        parts = ["<h2 id='analysis'>Outcomes, failures and where objects are</h2>"]
        parts.append("<h3>Tasks by outcome</h3>")
        parts.append(_outcome_table(self.outcomes))
        parts.append(
            "<p class='note'>Succeeded after recovering: a failure was raised inside the task "
            "and caught there; failed: the failure classes that escaped the task.</p>"
        )
        for n, mo in zip(self.numbers, self.motions, strict=True):
            parts.append(
                f"<h3 id='failure-clusters-{n}'>Motion clusters and their outcomes: "
                f"{e(mo.task)}, {e(mo.frame)} in {e(mo.reference)}</h3>"
            )
            if f"outcomes-{n}" in self.figures:
                parts.append(figure_html(self.figures[f"outcomes-{n}"], f"outcomes-{n}"))
            parts.append(
                "<p class='note'>Every episode that moved, succeeded or failed, clustered by "
                f"shape ({e(mo.clusterer)}, min_cluster_size {mo.min_cluster_size}, DTW on "
                f"{e(mo.shape)}); left, each cluster's success rate with its "
                f"{mo.confidence:.0%} Wilson interval against the overall rate (dashed); "
                "right, the clusters' stereotypes and, dashed red, the stereotypical bad "
                "motions: the failed attempts clustered and averaged on their own.</p>"
            )
            parts.append(_motion_table(mo, n))
            if mo.failure_motions:
                parts.append(_failure_table(mo, n))
            parts.append(
                "<ul class='comparison'>"
                + "".join(f"<li>{e(line)}</li>" for line in mo.comparison())
                + "</ul>"
            )
        parts.extend(f"<p class='note'>{e(note)}</p>" for note in self.motion_notes)
        parts.append("<h3 id='locations'>Where objects are</h3>")
        if self.location_note is not None:
            parts.append(f"<p class='warn'>{e(self.location_note)}</p>")
        if "sightings" in self.figures:
            parts.append(figure_html(self.figures["sightings"], "sightings-map"))
            parts.append(
                "<p class='note'>Every sighting (a perception result with a pose), seen from "
                "above in the world frame, one colour a kind; circles are the search areas "
                "(radius twice the spread, at least 3 cm), numbered best first: by how often "
                "the kind was seen there, then how often it was found newly put there.</p>"
            )
        parts.extend(_area_table(k) for k in self.locations)
        if self.co_occurrence is not None and self.co_occurrence.pairs:
            parts.append(_companion_table(self.co_occurrence))
        return "\n".join(parts)


def _iso(t: float) -> str:
    # Unix seconds (after 2000) read as dates; relative seconds of simulations stay numbers.
    if t > 946_684_800:
        return datetime.fromtimestamp(t, UTC).isoformat(timespec="seconds")
    return f"{t:.3f} s"


def _area_dict(a: Area, rank: int) -> dict[str, Any]:
    return {"rank": rank, **asdict(a)}


# --- computing -----------------------------------------------------------------------------


def build_analysis(
    episodes: Sequence[Trajectory],
    groups: Iterable[tuple[str, str, str]],
    output: Path,
    *,
    memories: Sequence[str | os.PathLike[str]] | None = None,
    clusterer: str = "hdbscan",
    min_cluster_size: int = 3,
) -> Analysis:
    """Compute the section, its plotly figures and PNG files (written into ``output``).

    Parameters
    ----------
    episodes : sequence of Trajectory
        The report's episodes.
    groups : iterable of (task, frame, reference)
        The groups to analyse: the report's, numbered from 1 in this order.
    output : Path
        The report's folder: ``<n>-outcomes.png`` and ``sightings.png``.
    memories : sequence of path, optional
        Task logs or folders of them, for the sightings map.
    clusterer, min_cluster_size
        Of the motion clustering.

    Returns
    -------
    Analysis
    """
    from robomem.analysis.locations import (
        NoLocationsError,
        areas,
        companions,
        dedupe,
        read_memories,
    )
    from robomem.analysis.outcomes import group_outcomes, motion_outcomes
    from robomem.errors import UsageError

    keys = list(groups)
    kinds = {k for k, _, _ in keys}
    table = group_outcomes([t for t in episodes if _kind(t) in kinds])
    result = Analysis(outcomes=table)
    for number, (task, frame, reference) in enumerate(keys, 1):
        members = [
            t for t in episodes if (_kind(t), t.frame, t.reference) == (task, frame, reference)
        ]
        try:
            mo = motion_outcomes(
                members,
                task=task,
                frame=frame,
                reference=reference,
                clusterer="dbscan" if clusterer == "dbscan" else "hdbscan",
                min_cluster_size=min_cluster_size,
            )
        except UsageError as exc:
            result.motion_notes.append(f"{task}, {frame} in {reference}: {exc}")
            continue
        result.motions.append(mo)
        result.numbers.append(number)
        result.figures[f"outcomes-{number}"] = _outcomes_figure(mo)
        name = f"{number}-outcomes"
        result.pngs[name] = _outcomes_png(mo, output / f"{name}.png")

    if not memories:
        result.location_note = (
            "No memories given (task logs with perception results): no sightings map. "
            "robomem report --memories DIR draws it."
        )
        return result
    try:
        mem = read_memories([Path(m) for m in memories])
    except NoLocationsError as exc:
        result.location_note = str(exc)
        return result
    result.memories = mem
    stays = dedupe(mem.sightings, mem.manipulations)
    frame = stays.frame or ""
    seen = [s for s in mem.sightings if s.frame == frame]
    for kind in sorted({s.kind for s in seen}, key=str.lower):
        result.locations.append(
            KindAreas(
                kind=kind,
                areas=tuple(areas(stays, kind)),
                sightings=sum(1 for s in seen if s.kind == kind),
            )
        )
    result.co_occurrence = companions(mem.sightings)
    if stays.other_frames:
        others = ", ".join(f"{n} in {f!r}" for f, n in sorted(stays.other_frames.items()))
        result.location_note = f"Sightings in other frames than {frame!r}, not drawn: {others}."
    result.figures["sightings"] = _sightings_figure(result, frame)
    result.pngs["sightings"] = _sightings_png(result, frame, output / "sightings.png")
    return result


def _kind(t: Trajectory) -> str:
    from robomem.learn import task_kind

    return task_kind(t)


def _bars(mo: MotionOutcomes) -> list[MotionCluster]:
    out = list(mo.clusters)
    if mo.did_not_move is not None:
        out.append(mo.did_not_move)
    return out


def _cluster_name(label: str) -> str:
    return {"noise": "noise", "none": "did not move"}.get(label, f"cluster {label}")


# --- figures -------------------------------------------------------------------------------


def _colour(c: MotionCluster) -> tuple[int, int, int]:
    if c.label in ("noise", "none"):
        return GREY
    return _VERDICT_COLOUR[c.verdict]


def _outcomes_figure(mo: MotionOutcomes) -> Any:
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    fig = make_subplots(
        rows=1,
        cols=2,
        column_widths=[0.38, 0.62],
        specs=[[{"type": "xy"}, {"type": "scene"}]],
        subplot_titles=("success rate per motion cluster", "stereotypes: good and bad"),
    )
    bars = _bars(mo)
    fig.add_trace(
        go.Scatter(
            x=[_cluster_name(c.label) for c in bars],
            y=[c.rate.rate for c in bars],
            mode="markers",
            marker={"size": 12, "color": [rgb(_colour(c)) for c in bars]},
            error_y={
                "type": "data",
                "symmetric": False,
                "array": [c.rate.high - c.rate.rate for c in bars],
                "arrayminus": [c.rate.rate - c.rate.low for c in bars],
            },
            text=[
                f"{c.rate.successes}/{c.rate.n} [{c.rate.low:.2f}, {c.rate.high:.2f}]" for c in bars
            ],
            hovertemplate="%{x}: %{text}<extra></extra>",
            name="success rate",
            showlegend=False,
        ),
        row=1,
        col=1,
    )
    if mo.overall is not None:
        fig.add_trace(
            go.Scatter(
                x=[_cluster_name(bars[0].label), _cluster_name(bars[-1].label)],
                y=[mo.overall.rate, mo.overall.rate],
                mode="lines",
                line={"dash": "dash", "color": "black", "width": 1},
                name=f"overall {mo.overall.rate:.2f}",
                showlegend=False,
            ),
            row=1,
            col=1,
        )
    fig.update_yaxes(range=[-0.02, 1.02], title_text="success rate", row=1, col=1)
    for c in mo.clusters:
        if c.stereotype is None:
            continue
        fig.add_trace(
            line3d(
                go,
                c.stereotype.positions,
                f"{_cluster_name(c.label)}: {c.rate.successes}/{c.rate.n} succeeded",
                {"width": 6, "color": rgb(_colour(c))},
            ),
            row=1,
            col=2,
        )
    for f in mo.failure_motions:
        classes = ", ".join(f"{k or '?'} {v}" for k, v in f.failures.items())
        fig.add_trace(
            line3d(
                go,
                f.stereotype.positions,
                f"bad motion {f.label}: {len(f.member_ids)} failures ({classes})",
                {"width": 5, "color": rgb(_BAD), "dash": "dash"},
            ),
            row=1,
            col=2,
        )
    fig.update_layout(
        height=520,
        margin={"l": 40, "r": 10, "t": 50, "b": 40},
        scene={
            "aspectmode": "data",
            "xaxis": {"title": {"text": f"x in {mo.reference} (m)"}},
            "yaxis": {"title": {"text": "y (m)"}},
            "zaxis": {"title": {"text": "z (m)"}},
        },
        legend={"x": 1.0, "y": 1.0},
    )
    return fig


def _outcomes_png(mo: MotionOutcomes, path: Path) -> Path:
    fig = mpl_figure(*INCHES["outcomes"])
    ax = fig.add_subplot(1, 2, 1)
    bars = _bars(mo)
    xs = np.arange(len(bars))
    for x, c in zip(xs, bars, strict=True):
        ax.errorbar(
            [x],
            [c.rate.rate],
            yerr=[[c.rate.rate - c.rate.low], [c.rate.high - c.rate.rate]],
            fmt="o",
            color=mpl_colour(_colour(c)),
            capsize=4,
        )
    if mo.overall is not None:
        ax.axhline(mo.overall.rate, color="black", linestyle="--", linewidth=1)
    ax.set_xticks(xs, [_cluster_name(c.label) for c in bars], rotation=30, ha="right")
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel(f"success rate ({mo.confidence:.0%} Wilson interval)")
    ax.set_title(f"{mo.task}: success per motion cluster")
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    for c in mo.clusters:
        if c.stereotype is not None:
            p = c.stereotype.positions
            ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=mpl_colour(_colour(c)), linewidth=2.5)
    for f in mo.failure_motions:
        p = f.stereotype.positions
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=mpl_colour(_BAD), linewidth=2.0, linestyle="--")
    ax3.set_title(
        "stereotypes: green above, red below the overall rate;\ndashed red: bad motions",
        fontsize=10,
    )
    ax3.set_xlabel(f"x in {mo.reference} (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    fig.tight_layout()
    return save_png(fig, path)


def _circle_radius(a: Area) -> float:
    return max(2.0 * a.spread, 0.03)


def _sightings_figure(result: Analysis, frame: str) -> Any:
    import plotly.graph_objects as go

    assert result.memories is not None
    fig = go.Figure()
    for index, k in enumerate(result.locations):
        hue = _KIND_PALETTE[index % len(_KIND_PALETTE)]
        seen = [s for s in result.memories.sightings if s.kind == k.kind and s.frame == frame]
        fig.add_trace(
            go.Scatter(
                x=[s.position[0] for s in seen],
                y=[s.position[1] for s in seen],
                mode="markers",
                marker={"size": 7, "color": rgb(hue), "opacity": 0.65},
                name=f"{k.kind}: {k.sightings} sightings",
                text=[f"{s.object} at {_iso(s.time)}" for s in seen],
                hovertemplate="%{text}<extra></extra>",
            )
        )
        for rank, a in enumerate(k.areas, 1):
            if not a.clustered:
                continue
            r = _circle_radius(a)
            fig.add_shape(
                type="circle",
                x0=a.centre[0] - r,
                x1=a.centre[0] + r,
                y0=a.centre[1] - r,
                y1=a.centre[1] + r,
                line={"color": rgb(hue), "width": 2},
            )
            fig.add_annotation(
                x=a.centre[0] + r,
                y=a.centre[1] + r,
                text=f"{k.kind} #{rank} ({a.occasions})",
                showarrow=False,
                font={"color": rgb(hue), "size": 11},
                xanchor="left",
            )
    fig.update_layout(
        title={"text": f"sightings and search areas, from above ({frame})"},
        height=560,
        xaxis={"title": {"text": f"x in {frame} (m)"}},
        yaxis={"title": {"text": f"y in {frame} (m)"}, "scaleanchor": "x", "scaleratio": 1},
    )
    return fig


def _sightings_png(result: Analysis, frame: str, path: Path) -> Path:
    from matplotlib.patches import Circle

    assert result.memories is not None
    fig = mpl_figure(*INCHES["sightings"])
    ax = fig.add_subplot(1, 1, 1)
    for index, k in enumerate(result.locations):
        colour = mpl_colour(_KIND_PALETTE[index % len(_KIND_PALETTE)])
        seen = [s for s in result.memories.sightings if s.kind == k.kind and s.frame == frame]
        ax.scatter(
            [s.position[0] for s in seen],
            [s.position[1] for s in seen],
            s=18,
            color=colour,
            alpha=0.65,
            label=f"{k.kind}: {k.sightings} sightings",
        )
        for rank, a in enumerate(k.areas, 1):
            if not a.clustered:
                continue
            r = _circle_radius(a)
            ax.add_patch(Circle(a.centre[:2], r, fill=False, edgecolor=colour, linewidth=1.5))
            ax.annotate(
                f"{k.kind} #{rank} ({a.occasions})",
                (a.centre[0] + r, a.centre[1] + r),
                color=colour,
                fontsize=8,
            )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"x in {frame} (m)")
    ax.set_ylabel(f"y in {frame} (m)")
    ax.set_title("sightings and search areas, from above")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return save_png(fig, path)


# --- tables --------------------------------------------------------------------------------


def _td(text: str, cls: str = "") -> str:
    klass = f" class='{cls}'" if cls else ""
    return f"<td{klass}>{html.escape(text)}</td>"


def _outcome_table(table: OutcomeTable) -> str:
    head = (
        "<tr><th class='text'>task kind</th><th class='text'>outcome</th><th>tasks</th>"
        "<th>share</th></tr>"
    )
    rows: list[str] = []
    for kind, counts in table.kinds().items():
        total = sum(counts.values())
        rows.extend(
            "<tr>"
            + _td(kind, "text")
            + _td(g.description, "text")
            + _td(str(g.count))
            + _td(f"{g.count / total:.0%}" if total else "–")
            + "</tr>"
            for g in table.of(kind)
        )
    return f"<table class='outcomes'>{head}{''.join(rows)}</table>"


def _motion_table(mo: MotionOutcomes, n: int) -> str:
    head = (
        "<tr><th class='text'>cluster</th><th>episodes</th><th>succeeded</th>"
        f"<th>success rate [{mo.confidence:.0%} interval]</th><th class='text'>against the "
        "overall rate</th><th class='text'>failures</th><th class='text'>shape</th></tr>"
    )
    rows = []
    for c in _bars(mo):
        failures = ", ".join(f"{k or '?'} {v}" for k, v in c.failures.items()) or "–"
        verdict = "–" if c.label == "none" else c.verdict
        rows.append(
            f"<tr data-cluster='{html.escape(c.label)}' data-verdict='{html.escape(verdict)}'>"
            + _td(_cluster_name(c.label), "text")
            + _td(str(c.rate.n))
            + _td(str(c.rate.successes))
            + _td(f"{c.rate.rate:.2f} [{c.rate.low:.2f}, {c.rate.high:.2f}]")
            + _td(verdict, "text")
            + _td(failures, "text")
            + _td(c.description, "text")
            + "</tr>"
        )
    return f"<table class='motion-outcomes' id='motion-outcomes-{n}'>{head}{''.join(rows)}</table>"


def _failure_table(mo: MotionOutcomes, n: int) -> str:
    head = (
        "<tr><th class='text'>bad motion</th><th>failures</th><th class='text'>classes</th>"
        "<th class='text'>nearest cluster</th><th class='text'>shape</th></tr>"
    )
    rows = []
    for f in mo.failure_motions:
        nearest = f.nearest
        near = "–" if nearest is None else f"{nearest} (DTW {f.distances[nearest]:.2f})"
        rows.append(
            "<tr>"
            + _td(f.label, "text")
            + _td(str(len(f.member_ids)))
            + _td(", ".join(f"{k or '?'} {v}" for k, v in f.failures.items()), "text")
            + _td(near, "text")
            + _td(f.description, "text")
            + "</tr>"
        )
    return f"<table class='failure-motions' id='failure-motions-{n}'>{head}{''.join(rows)}</table>"


def _area_table(k: KindAreas) -> str:
    head = (
        f"<tr><th colspan='7' class='text'>{html.escape(k.kind)}: {k.sightings} sightings"
        "</th></tr><tr><th>#</th><th class='text'>centre (m)</th><th>spread (m)</th>"
        "<th>seen</th><th>put there</th><th class='text'>last seen</th>"
        "<th class='text'>kind of area</th></tr>"
    )
    rows = []
    for rank, a in enumerate(k.areas, 1):
        centre = ", ".join(f"{v:.3f}" for v in a.centre)
        rows.append(
            f"<tr data-rank='{rank}'>"
            + _td(str(rank))
            + _td(f"({centre})", "text")
            + _td(f"{a.spread:.3f}")
            + _td(str(a.occasions))
            + _td(str(a.count))
            + _td(_iso(a.last_seen), "text")
            + _td("cluster" if a.clustered else "a lone sighting", "text")
            + "</tr>"
        )
    return f"<table class='areas'>{head}{''.join(rows)}</table>"


def _companion_table(co: CoOccurrence) -> str:
    head = (
        "<tr><th class='text'>seen together</th><th class='text'>with</th><th>scenes "
        "together</th><th>scenes of each</th><th>strength</th></tr>"
    )
    rows = [
        "<tr>"
        + _td(p.a, "text")
        + _td(p.b, "text")
        + _td(str(p.together))
        + _td(f"{p.scenes_a} / {p.scenes_b}")
        + _td(f"{p.strength:.2f}")
        + "</tr>"
        for p in co.pairs
    ]
    note = (
        "<p class='note'>Two objects are seen together when both are seen in one scene "
        "(sightings close in time) close to each other; strength = scenes together / the "
        "fewer scenes of the two. A strong companion seen since elsewhere tells "
        "<code>robomem where</code> to search there first.</p>"
    )
    return f"<h4>Seen together</h4><table class='companions'>{head}{''.join(rows)}</table>{note}"
