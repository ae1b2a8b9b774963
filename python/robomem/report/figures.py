"""The report's plotly figures, for the page: per group the trajectories in 3-D, the
clustering and the recall examples; the timings."""

from __future__ import annotations

import html
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from robomem.model import Trajectory
from robomem.report.geometry import dendrogram_layout, tube_mesh
from robomem.report.groups import Group, episode_name
from robomem.report.model import Clusterer, RecallTask
from robomem.report.style import (
    GREY,
    PALETTE,
    RED,
    cluster_hue,
    colour_scale,
    line3d,
    rgb,
    shade,
    time_fraction,
)

if TYPE_CHECKING:
    from robomem.kb import StoredMotion


def _scene(reference: str) -> dict[str, Any]:
    return {
        "xaxis": {"title": {"text": f"x (m, {reference})"}},
        "yaxis": {"title": {"text": "y (m)"}},
        "zaxis": {"title": {"text": "z (m)"}},
        "aspectmode": "data",
    }


def _joined(
    trajs: Sequence[Trajectory], names: Sequence[str]
) -> tuple[list[float | None], list[float | None], list[float | None], list[float], list[str]]:
    """Coordinates of several paths in one trace (None between them), their time
    fractions and hover texts."""
    xs: list[float | None] = []
    ys: list[float | None] = []
    zs: list[float | None] = []
    cs: list[float] = []
    texts: list[str] = []
    for traj, name in zip(trajs, names, strict=True):
        frac = time_fraction(traj.times)
        t0 = float(traj.times[0]) if len(traj) else 0.0
        for p, f, t in zip(traj.positions, frac, traj.times, strict=True):
            xs.append(float(p[0]))
            ys.append(float(p[1]))
            zs.append(float(p[2]))
            cs.append(float(f))
            texts.append(f"{name}<br>t = {float(t) - t0:.2f} s")
        xs.append(None)
        ys.append(None)
        zs.append(None)
        cs.append(0.0)
        texts.append("")
    return xs, ys, zs, cs, texts


def _path_trace(
    go: Any,
    trajs: Sequence[Trajectory],
    names: Sequence[str],
    hue: tuple[int, int, int],
    legend: str,
    *,
    width: float = 3.0,
    dash: str = "solid",
) -> list[Any]:
    """One trace of several paths coloured light to dark along time, and a trace of no
    data for the legend (a colour-scaled line shows in the legend as black)."""
    xs, ys, zs, cs, texts = _joined(trajs, names)
    return [
        go.Scatter3d(
            x=xs,
            y=ys,
            z=zs,
            mode="lines",
            name=legend,
            legendgroup=legend,
            showlegend=False,
            line={
                "color": cs,
                "colorscale": colour_scale(hue),
                "cmin": 0,
                "cmax": 1,
                "width": width,
                "dash": dash,
            },
            text=texts,
            hoverinfo="text",
            connectgaps=False,
        ),
        go.Scatter3d(
            x=[None],
            y=[None],
            z=[None],
            mode="lines",
            name=legend,
            legendgroup=legend,
            line={"color": rgb(hue), "width": 6, "dash": dash},
            hoverinfo="skip",
        ),
    ]


def _stereotype_traces(
    go: Any, motion: StoredMotion, hue: tuple[int, int, int], legend: str
) -> list[Any]:
    st = motion.stereotype
    p = st.positions
    vertices, faces = tube_mesh(p, st.tube_radius)
    name = f"motion {motion.id}"
    return [
        go.Mesh3d(
            x=vertices[:, 0],
            y=vertices[:, 1],
            z=vertices[:, 2],
            i=faces[:, 0],
            j=faces[:, 1],
            k=faces[:, 2],
            color=rgb(hue),
            opacity=0.12,
            name=f"{name}: tube ({st.coverage:.0%} of members)",
            legendgroup=f"{legend}: tube",
            showlegend=True,
            hoverinfo="name",
            flatshading=True,
        ),
        line3d(
            go,
            p,
            f"{name}: stereotype",
            {"color": rgb(shade(hue)), "width": 9},
            legendgroup=f"{legend}: stereotype",
            text=[
                f"{name} (stereotype)<br>t = {t:.2f} s<br>tube radius {r * 1000:.1f} mm"
                for t, r in zip(st.times, st.tube_radius, strict=True)
            ],
            hoverinfo="text",
        ),
        go.Scatter3d(
            x=[p[0, 0], p[-1, 0]],
            y=[p[0, 1], p[-1, 1]],
            z=[p[0, 2], p[-1, 2]],
            mode="markers",
            name=f"{name}: start and end",
            legendgroup=f"{legend}: stereotype",
            showlegend=False,
            marker={"size": [5, 7], "symbol": ["circle", "diamond"], "color": rgb(shade(hue))},
            text=[f"{name} start", f"{name} end"],
            hoverinfo="text",
        ),
    ]


def trajectory_figure(g: Group, episodes: Sequence[Trajectory]) -> Any:
    import plotly.graph_objects as go

    fig = go.Figure()
    for k, motion in enumerate(g.motions):
        hue = cluster_hue(k)
        idx = g.members[motion.id]
        legend = f"motion {motion.id}: cluster {k}, {len(idx)} episodes"
        fig.add_traces(
            _path_trace(
                go,
                [episodes[i] for i in idx],
                [episode_name(episodes[i], i) + f", motion {motion.id}" for i in idx],
                hue,
                legend,
            )
        )
        fig.add_traces(_stereotype_traces(go, motion, hue, f"motion {motion.id}"))
    fig.add_traces(
        _path_trace(
            go,
            [episodes[i] for i in g.noise],
            [episode_name(episodes[i], i) + ", noise" for i in g.noise],
            GREY,
            f"noise: {len(g.noise)} episodes",
        )
    )
    held = [i for i in g.held if len(episodes[i]) > 1]
    fig.add_traces(
        _path_trace(
            go,
            [episodes[i] for i in held],
            [
                episode_name(episodes[i], i) + f", {episodes[i].meta.get('outcome', '?')}"
                for i in held
            ],
            RED,
            f"not learned from: {len(g.held)} episodes",
            width=2.0,
            dash="dash",
        )
    )
    fig.update_layout(
        title={
            "text": f"{g.task}: {g.frame} in {g.reference}. Trajectories by cluster, light to "
            "dark along time; stereotypes inside their tubes"
        },
        scene=_scene(g.reference),
        height=720,
        margin={"l": 0, "r": 0, "t": 60, "b": 0},
        legend={"itemsizing": "constant"},
    )
    return fig


def clustering_figure(g: Group, episodes: Sequence[Trajectory], clusterer: Clusterer) -> Any | None:
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    if g.kdist is None or g.kdist_index is None or g.k is None:
        return None
    names = [episode_name(episodes[g.chosen[j]], g.chosen[j]) for j in g.kdist_index]
    two = g.linkage is not None
    fig = make_subplots(
        rows=1,
        cols=2 if two else 1,
        subplot_titles=(
            [f"sorted {g.k}-distances (core distances)", "HDBSCAN: mutual reachability tree"]
            if two
            else [f"sorted {g.k}-distances"]
        ),
    )
    fig.add_trace(
        go.Scatter(
            x=list(range(len(g.kdist))),
            y=g.kdist.tolist(),
            mode="lines+markers",
            name=f"{g.k}-distance",
            text=names,
            hovertemplate="%{text}<br>%{y:.4f}<extra></extra>",
        ),
        row=1,
        col=1,
    )
    if g.eps is not None:
        fig.add_hline(
            y=g.eps,
            line_dash="dash",
            line_color=rgb(RED),
            row=1,
            col=1,
            annotation_text=f"eps = {g.eps:.4g} (suggest_eps, as learn)",
        )
    if g.linkage is not None:
        tree = dendrogram_layout(g.linkage)
        label_of = g.labels
        for xs, ys in zip(tree["icoord"], tree["dcoord"], strict=True):
            fig.add_trace(
                go.Scatter(
                    x=xs,
                    y=ys,
                    mode="lines",
                    line={"color": "#555", "width": 1.5},
                    showlegend=False,
                    hoverinfo="skip",
                ),
                row=1,
                col=2,
            )
        leaves = tree["leaves"]
        xs_leaf = [5 + 10 * n for n in range(len(leaves))]
        colours = []
        texts = []
        for leaf in leaves:
            ep = g.chosen[leaf]
            c = label_of.get(ep)
            colours.append(rgb(GREY if c is None else cluster_hue(c)))
            texts.append(episode_name(episodes[ep], ep) + ("" if c is None else f", cluster {c}"))
        fig.add_trace(
            go.Scatter(
                x=xs_leaf,
                y=[0.0] * len(leaves),
                mode="markers",
                marker={"color": colours, "size": 10},
                text=texts,
                hoverinfo="text",
                name="episodes (KB cluster colour)",
            ),
            row=1,
            col=2,
        )
        fig.update_xaxes(showticklabels=False, title_text="episodes", row=1, col=2)
        fig.update_yaxes(title_text="mutual reachability (DTW)", row=1, col=2)
    fig.update_xaxes(title_text="episodes, sorted", row=1, col=1)
    fig.update_yaxes(title_text="DTW distance", row=1, col=1)
    fig.update_layout(
        height=430,
        title={"text": f"clustering: {clusterer}, min_cluster_size {g.min_cluster_size}"},
        showlegend=False,
        margin={"t": 80},
    )
    return fig


def recall_figure(g: Group) -> Any | None:
    import plotly.graph_objects as go

    if not g.recall:
        return None
    fig = go.Figure()
    spans: list[tuple[int, int]] = []
    for n, (task, best) in enumerate(g.recall):
        first = len(fig.data)
        visible = n == 0
        if best is not None:
            stored = best.candidate.motion.stereotype.positions
            after = best.motion.positions
            name = f"motion {best.candidate.id}"
            fig.add_trace(
                line3d(
                    go,
                    stored,
                    f"{name} as stored (before)",
                    {"color": rgb(PALETTE[0]), "width": 5, "dash": "dash"},
                    visible=visible,
                )
            )
            vertices, faces = tube_mesh(after, best.motion.tube_radius)
            fig.add_trace(
                go.Mesh3d(
                    x=vertices[:, 0],
                    y=vertices[:, 1],
                    z=vertices[:, 2],
                    i=faces[:, 0],
                    j=faces[:, 1],
                    k=faces[:, 2],
                    color=rgb(PALETTE[2]),
                    opacity=0.1,
                    name="adapted tube",
                    visible=visible,
                    hoverinfo="name",
                    flatshading=True,
                )
            )
            fig.add_trace(
                line3d(
                    go,
                    after,
                    f"{name} adapted (after)",
                    {"color": rgb(shade(PALETTE[2])), "width": 7},
                    visible=visible,
                )
            )
        if task.actual is not None:
            a = task.actual.positions
            fig.add_trace(
                line3d(
                    go,
                    a,
                    "what the robot did",
                    {"color": rgb(GREY), "width": 3},
                    visible=visible,
                )
            )
        fig.add_trace(
            go.Scatter3d(
                x=[task.start[0], task.goal[0]],
                y=[task.start[1], task.goal[1]],
                z=[task.start[2], task.goal[2]],
                mode="markers",
                name="new start and goal",
                visible=visible,
                marker={"size": 7, "symbol": ["circle", "diamond"], "color": rgb(RED)},
            )
        )
        spans.append((first, len(fig.data)))
    buttons = []
    for n, ((task, best), (lo, hi)) in enumerate(zip(g.recall, spans, strict=True)):
        mask = [lo <= i < hi for i in range(len(fig.data))]
        what = f"motion {best.candidate.id}" if best is not None else "no candidate"
        buttons.append(
            {
                "label": f"{n + 1}: {what}",
                "method": "update",
                "args": [{"visible": mask}, {"title.text": _recall_title(task, best)}],
            }
        )
    first_task, first_best = g.recall[0]
    fig.update_layout(
        title={"text": _recall_title(first_task, first_best)},
        scene=_scene(g.reference),
        height=620,
        margin={"l": 0, "r": 0, "t": 90, "b": 0},
        updatemenus=[
            {
                "buttons": buttons,
                "x": 0.0,
                "y": 1.0,
                "xanchor": "left",
                "yanchor": "top",
                "direction": "down",
            }
        ],
    )
    return fig


def _recall_title(task: RecallTask, best: Any) -> str:
    head = html.escape(task.label)
    if best is None:
        return f"{head}: no stored motion within eps"
    return f"{head}<br>motion {best.candidate.id}: stored (dashed) and adapted (solid)"


def timings_figure(stages: Sequence[tuple[str, float, str]]) -> Any:
    import plotly.graph_objects as go

    labels = [f"{s} ({by})" for s, _, by in stages]
    fig = go.Figure(
        go.Bar(
            x=[t for _, t, _ in stages],
            y=labels,
            orientation="h",
            text=[f"{t:.2f} s" for _, t, _ in stages],
            textposition="outside",
            cliponaxis=False,
            marker={
                "color": [rgb(PALETTE[0] if by == "report" else PALETTE[1]) for _, _, by in stages]
            },
        )
    )
    fig.update_layout(
        title={"text": "timings (seconds)"},
        height=max(260, 40 + 28 * len(stages)),
        yaxis={"autorange": "reversed"},
        xaxis={"title": {"text": "seconds"}},
        margin={"l": 320},
    )
    return fig
