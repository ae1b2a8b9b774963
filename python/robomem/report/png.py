"""The report's figures as PNG files (matplotlib on an Agg canvas, no pyplot): per group
``<n>-trajectories.png``, ``<n>-clustering.png`` and ``<n>-recall.png``;
``timings.png``."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robomem.model import Trajectory
from robomem.report.geometry import dendrogram_layout, tube_mesh
from robomem.report.groups import Group
from robomem.report.model import Clusterer
from robomem.report.style import (
    GREY,
    INCHES,
    PALETTE,
    PNG_DPI,
    RECALL_COLUMNS,
    RED,
    FloatArray,
    cluster_hue,
    colour_ramp,
    mpl_colour,
    mpl_figure,
    png_size,
    save_png,
    shade,
    time_fraction,
)


def _mpl_path(
    ax: Any, traj: Trajectory, hue: tuple[int, int, int], width: float, style: str = "solid"
) -> None:
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    p = np.asarray(traj.positions, dtype=np.float64)
    if p.shape[0] < 2:
        return
    segments = np.stack([p[:-1], p[1:]], axis=1)
    frac = time_fraction(traj.times)
    colours = colour_ramp(hue, (frac[:-1] + frac[1:]) / 2)
    ax.add_collection3d(
        Line3DCollection(segments, colors=colours, linewidths=width, linestyles=style)
    )


def _mpl_tube(
    ax: Any,
    positions: FloatArray,
    radius: FloatArray,
    hue: tuple[int, int, int],
    alpha: float = 0.06,
) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    # The mesh's own triangles, all of three vertices: plot_surface cuts its grid into
    # patches of unequal size, pads them with uninitialised values and projects those
    # too (a spurious overflow warning, now and then).
    vertices, faces = tube_mesh(positions, radius, sides=12)
    ax.add_collection3d(
        Poly3DCollection(vertices[faces], facecolors=mpl_colour(hue), alpha=alpha, linewidths=0)
    )


def _equal_box(ax: Any, points: FloatArray) -> None:
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-3)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))


def trajectory_png(g: Group, episodes: Sequence[Trajectory], path: Path) -> Path:
    from matplotlib.lines import Line2D

    fig = mpl_figure(*INCHES["trajectories"])
    ax: Any = fig.add_subplot(projection="3d")
    handles = []
    everything = []
    for k, motion in enumerate(g.motions):
        hue = cluster_hue(k)
        for i in g.members[motion.id]:
            _mpl_path(ax, episodes[i], hue, 1.2)
            everything.append(episodes[i].positions)
        st = motion.stereotype
        _mpl_tube(ax, st.positions, st.tube_radius, hue)
        ax.plot(*st.positions.T, color=mpl_colour(shade(hue)), linewidth=3.5)
        everything.append(st.positions)
        handles.append(
            Line2D(
                [],
                [],
                color=mpl_colour(hue),
                linewidth=3,
                label=f"motion {motion.id}: cluster {k}, {len(g.members[motion.id])} episodes",
            )
        )
    for i in g.noise:
        _mpl_path(ax, episodes[i], GREY, 1.0)
        everything.append(episodes[i].positions)
    handles.append(Line2D([], [], color=mpl_colour(GREY), label=f"noise: {len(g.noise)}"))
    for i in g.held:
        if len(episodes[i]) > 1:
            _mpl_path(ax, episodes[i], RED, 0.8, "dashed")
            everything.append(episodes[i].positions)
    handles.append(
        Line2D(
            [],
            [],
            color=mpl_colour(RED),
            linestyle="--",
            label=f"not learned from: {len(g.held)}",
        )
    )
    if everything:
        _equal_box(ax, np.concatenate(everything))
    ax.set_xlabel(f"x (m, {g.reference})")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(handles=handles, loc="upper left", fontsize=9)
    fig.suptitle(
        f"{g.task}: {g.frame} in {g.reference} (trajectories light to dark along time; "
        "stereotypes in their tubes)"
    )
    return save_png(fig, path)


def clustering_png(g: Group, clusterer: Clusterer, path: Path) -> Path:
    fig = mpl_figure(*INCHES["clustering"])
    assert g.kdist is not None and g.k is not None
    two = g.linkage is not None
    ax = fig.add_subplot(1, 2 if two else 1, 1)
    ax.plot(np.arange(g.kdist.size), g.kdist, "o-", label=f"{g.k}-distance (sorted)")
    if g.eps is not None:
        ax.axhline(g.eps, color=mpl_colour(RED), linestyle="--", label=f"eps = {g.eps:.4g}")
    ax.set_xlabel("episodes, sorted")
    ax.set_ylabel("DTW distance")
    ax.set_title(f"sorted {g.k}-distances")
    ax.legend()
    if g.linkage is not None:
        tree = dendrogram_layout(g.linkage)
        ax2 = fig.add_subplot(1, 2, 2)
        for xs, ys in zip(tree["icoord"], tree["dcoord"], strict=True):
            ax2.plot(xs, ys, color="#555555", linewidth=1.2)
        label_of = g.labels
        for n, leaf in enumerate(tree["leaves"]):
            c = label_of.get(g.chosen[leaf])
            ax2.plot(
                5 + 10 * n,
                0,
                "o",
                color=mpl_colour(GREY if c is None else cluster_hue(c)),
                markersize=8,
            )
        ax2.set_xticks([])
        ax2.set_xlabel("episodes (KB cluster colour)")
        ax2.set_ylabel("mutual reachability (DTW)")
        ax2.set_title("HDBSCAN: mutual reachability tree")
    fig.suptitle(f"clustering: {clusterer}, min_cluster_size {g.min_cluster_size}")
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.12, top=0.82, wspace=0.2)
    return save_png(fig, path)


def recall_png(g: Group, path: Path) -> Path:
    n = len(g.recall)
    w, h = png_size("recall", n)
    fig = mpl_figure(w / PNG_DPI, h / PNG_DPI)
    cols = min(RECALL_COLUMNS, n)
    rows = math.ceil(n / RECALL_COLUMNS)
    for k, (task, best) in enumerate(g.recall):
        ax: Any = fig.add_subplot(rows, cols, k + 1, projection="3d")
        pts = [task.start[np.newaxis], task.goal[np.newaxis]]
        if best is not None:
            stored = best.candidate.motion.stereotype.positions
            after = best.motion.positions
            _mpl_tube(ax, after, best.motion.tube_radius, PALETTE[2])
            ax.plot(*stored.T, "--", color=mpl_colour(PALETTE[0]), linewidth=1.8, label="stored")
            ax.plot(*after.T, color=mpl_colour(shade(PALETTE[2])), linewidth=2.2, label="adapted")
            pts += [stored, after]
        if task.actual is not None:
            ax.plot(
                *task.actual.positions.T, color=mpl_colour(GREY), linewidth=1.2, label="robot did"
            )
            pts.append(task.actual.positions)
        ax.scatter(*np.stack([task.start, task.goal]).T, color=mpl_colour(RED), s=25)
        _equal_box(ax, np.concatenate(pts))
        what = f"motion {best.candidate.id}" if best is not None else "no candidate"
        label = task.label if len(task.label) <= 48 else task.label[:45] + "…"
        ax.set_title(f"{k + 1}: {what}\n{label}", fontsize=8)
        ax.tick_params(labelsize=6)
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.02, top=0.92, wspace=0.05, hspace=0.15)
    return save_png(fig, path)


def timings_png(stages: Sequence[tuple[str, float, str]], path: Path) -> Path:
    fig = mpl_figure(*INCHES["timings"])
    ax = fig.add_subplot(1, 1, 1)
    y = np.arange(len(stages))
    colours = [mpl_colour(PALETTE[0] if by == "report" else PALETTE[1]) for _, _, by in stages]
    ax.barh(y, [t for _, t, _ in stages], color=colours)
    ax.set_yticks(y, [f"{s} ({by})" for s, _, by in stages], fontsize=8)
    ax.invert_yaxis()
    for k, (_, t, _) in enumerate(stages):
        ax.text(t, k, f" {t:.2f} s", va="center", fontsize=8)
    ax.set_xlabel("seconds")
    ax.set_title("timings")
    fig.subplots_adjust(left=0.42, right=0.95, bottom=0.14, top=0.9)
    return save_png(fig, path)
