"""The visual report: what robomem learned from a set of episodes, in one HTML file.

:func:`build_report` reads an episode store and the motion KB that ``robomem learn``
filled from it, and writes into a folder:

- ``index.html``: one self-contained page (plotly, with plotly.js embedded inline in one
  ``<script id="plotly-js">``; the page fetches nothing when opened, from the network or
  from disk). Per group of episodes (task kind, moving frame, reference frame):

  * an interactive 3-D view of the trajectories coloured by cluster (noise grey; the
    episodes not learned from, e.g. the failed ones, dashed red), each trajectory going
    from light to dark along time, and every stored stereotype as a thick line inside
    its spread, a tube of radius ``tube_radius``;
  * the clustering: the sorted k-distance curve (with the eps chosen for DBSCAN; for
    HDBSCAN the core distances of ``min_samples = min_cluster_size``) and, for HDBSCAN,
    the single-linkage tree of mutual reachability distances it condenses;
  * a table per cluster (stored motion): members, success rate, spread, Δ, …;
  * recall examples: the stored stereotype before and after adaptation to a new start
    and goal (by default the start and end of each held-out episode that moved, with the
    DTW distance of both to what the robot did);

  and the timings of each stage.
- the same figures as PNG files (matplotlib, Agg canvas): ``1-trajectories.png``,
  ``1-clustering.png``, ``1-recall.png`` (the number is the group's), ``timings.png``;
- ``report.json``: every number the page shows, for machines.

**Clusters come from the KB.** Every stored stereotype lists its members' task ids
(``member_ids``); the report colours those episodes by the stereotype they went into.
Task ids are unique within an experiment, not across experiments, so an id is resolved
among the group's episodes preferring, in turn, the episodes of the outcome learned from,
those not yet taken by another stereotype, and the one nearest to the stereotype (DTW).
The report also recomputes the clustering exactly as :func:`robomem.kb.learn` does (the
same selection of episodes, in store order, and the same clusterer) and says whether it
agrees with the KB; it does when the KB was learned from this store with the settings
given to the report (``clusterer``, ``min_cluster_size``, ``outcome``).
"""

from __future__ import annotations

import html
import json
import math
import os
import re
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, cast

import numpy as np
import numpy.typing as npt

from robomem.errors import UsageError
from robomem.model import Trajectory

if TYPE_CHECKING:
    from matplotlib.figure import Figure as MplFigure

    from robomem.kb import MotionKB, StoredMotion
    from robomem.report_analysis import Analysis

__all__ = [
    "PNG_DPI",
    "ClusterRow",
    "GroupReport",
    "RecallRow",
    "RecallTask",
    "Report",
    "build_report",
    "held_out_tasks",
    "parse_recall_task",
    "png_size",
    "tube_mesh",
]

FloatArray = npt.NDArray[np.float64]

PNG_DPI = 100
"""Pixels per inch of the PNG files: a figure of w × h inches is ``100 w × 100 h`` pixels."""

_INCHES: dict[str, tuple[float, float]] = {
    "trajectories": (12.0, 8.0),
    "clustering": (12.0, 5.0),
    "timings": (10.0, 4.5),
    "outcomes": (12.0, 5.0),  # the analysis section (robomem.report_analysis)
    "sightings": (8.0, 7.0),
}
_RECALL_PANEL = 4.0  # inches per recall panel, three to a row
_RECALL_COLUMNS = 3

# Cluster hues (matplotlib's tab10 without its red and grey, kept for the held-out
# episodes and noise).
_PALETTE: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (188, 189, 34),
    (23, 190, 207),
)
_GREY = (127, 127, 127)
_RED = (214, 39, 40)

Clusterer = Literal["hdbscan", "dbscan"]
OutcomeFilter = Literal["succeeded", "failed", "unknown", "any"]
NoisePolicy = Literal["keep", "drop"]


# --- values ------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RecallTask:
    """A move to recall a motion for: from ``start`` to ``goal``.

    Attributes
    ----------
    start, goal : ndarray of shape (3,)
        In the group's reference frame.
    label : str
        How the report names it.
    actual : Trajectory or None
        What the robot did for it, when it comes from an episode (compared by DTW).
    """

    start: FloatArray
    goal: FloatArray
    label: str
    actual: Trajectory | None = None


@dataclass(frozen=True)
class ClusterRow:
    """One stored stereotype, as the cluster table shows it.

    Attributes
    ----------
    motion_id : int
        Its id in the KB.
    cluster : int
        Its number in the group (0, 1, … in id order: the order learn stored them).
    robot : str
        The KB's robot key.
    n_members : int
        ``len(member_ids)``, as the KB stores it.
    member_ids : tuple of str
        The members' task ids.
    resolved : int
        Members found among the episodes.
    success_rate : float or None
        As stored.
    delta : float
        ``|end − start|`` of the stereotype, metres.
    n_points : int
    duration : float
        Seconds.
    tube_mean, tube_max : float
        Mean and largest tube radius, metres.
    std_mean : float
        Mean over the points of the norm of the per-coordinate standard deviation, metres.
    method : str
    experiments : Mapping[str, int]
        Resolved members per experiment folder.
    """

    motion_id: int
    cluster: int
    robot: str
    n_members: int
    member_ids: tuple[str, ...]
    resolved: int
    success_rate: float | None
    delta: float
    n_points: int
    duration: float
    tube_mean: float
    tube_max: float
    std_mean: float
    method: str
    experiments: Mapping[str, int]


@dataclass(frozen=True)
class RecallRow:
    """One recall example: the task, the best candidate, and how adaptation moved it."""

    label: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    delta: float
    candidates: int
    motion_id: int | None
    score: float | None
    delta_difference: float | None
    max_shift: float | None
    dtw_before: float | None
    dtw_after: float | None
    held_out: bool = False  # the start and end of a held-out episode, not a given task


@dataclass(frozen=True)
class GroupReport:
    """What the report says of one group (task kind, frame, reference)."""

    number: int
    task: str
    frame: str
    reference: str
    episodes: int
    learned_from: int
    clusters: tuple[ClusterRow, ...]
    noise: tuple[str, ...]
    held_out: int
    unresolved: tuple[str, ...]
    recomputed_clusters: int | None
    agrees: bool | None
    agreement: str
    k: int | None
    k_distances: tuple[float, ...]
    eps: float | None
    recall: tuple[RecallRow, ...]


@dataclass(frozen=True)
class Report:
    """What :func:`build_report` wrote.

    Attributes
    ----------
    html : Path
        ``index.html``.
    json : Path
        ``report.json``.
    pngs : Mapping[str, Path]
        Figure name (``"1-trajectories"``, …, ``"timings"``) to its PNG file.
    groups : tuple of GroupReport
    timings : tuple of (stage, seconds, measured by)
    figures : Mapping[str, Any]
        The plotly figures by name (for inspection; the page embeds them).
    """

    html: Path
    json: Path
    pngs: Mapping[str, Path]
    groups: tuple[GroupReport, ...]
    timings: tuple[tuple[str, float, str], ...]
    figures: Mapping[str, Any] = field(default_factory=dict)


# --- small helpers -----------------------------------------------------------------------


def png_size(name: str, n_recall: int = 0) -> tuple[int, int]:
    """The pixel size (width, height) of a figure's PNG file.

    ``name`` is ``"trajectories"``, ``"clustering"``, ``"timings"``, ``"outcomes"``,
    ``"sightings"`` or ``"recall"`` (with ``n_recall`` panels, three to a row).

    Examples
    --------
    >>> png_size("trajectories"), png_size("recall", 4)
    ((1200, 800), (1200, 800))
    """
    if name == "recall":
        if n_recall < 1:
            raise UsageError("a recall figure needs at least one example")
        cols = min(_RECALL_COLUMNS, n_recall)
        rows = math.ceil(n_recall / _RECALL_COLUMNS)
        return round(cols * _RECALL_PANEL * PNG_DPI), round(rows * _RECALL_PANEL * PNG_DPI)
    w, h = _INCHES[name]
    return round(w * PNG_DPI), round(h * PNG_DPI)


def parse_recall_task(text: str, label: str | None = None) -> RecallTask:
    """A task from six numbers ``SX SY SZ GX GY GZ`` (separated by commas or spaces).

    Examples
    --------
    >>> t = parse_recall_task("0.3,0,0.59, 0.45 -0.15 0.2")
    >>> t.start.tolist(), t.goal.tolist(), t.label
    ([0.3, 0.0, 0.59], [0.45, -0.15, 0.2], 'given (0.450, -0.150, 0.200)')
    """
    parts = [p for p in re.split(r"[,\s]+", text.strip()) if p]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 6 or not all(math.isfinite(v) for v in values):
        raise UsageError(
            f"a recall task is six finite numbers, start then goal (SX SY SZ GX GY GZ), "
            f"got {text!r}"
        )
    start, goal = np.array(values[:3]), np.array(values[3:])
    name = label or "given ({:.3f}, {:.3f}, {:.3f})".format(*goal)
    return RecallTask(start=start, goal=goal, label=name)


def _rgb(c: tuple[float, float, float]) -> str:
    return f"rgb({round(c[0])},{round(c[1])},{round(c[2])})"


def _mix(c: tuple[int, int, int], other: tuple[int, int, int], t: float) -> tuple[float, ...]:
    return tuple((1 - t) * a + t * b for a, b in zip(c, other, strict=True))


def _light(c: tuple[int, int, int]) -> tuple[float, float, float]:
    r, g, b = _mix(c, (255, 255, 255), 0.72)
    return (r, g, b)


def _dark(c: tuple[int, int, int]) -> tuple[float, float, float]:
    r, g, b = _mix(c, (0, 0, 0), 0.45)
    return (r, g, b)


def _scale(c: tuple[int, int, int]) -> list[list[Any]]:
    """A plotly colour scale from a light tint of ``c`` (time 0) to a dark shade (the end)."""
    return [[0.0, _rgb(_light(c))], [0.5, _rgb(c)], [1.0, _rgb(_dark(c))]]


def _mpl_colour(c: tuple[float, ...]) -> tuple[float, float, float]:
    return (c[0] / 255.0, c[1] / 255.0, c[2] / 255.0)


def _ramp(c: tuple[int, int, int], t: FloatArray) -> FloatArray:
    """RGB rows (0..1) from light to dark along ``t`` in [0, 1] (matplotlib colours)."""
    light, mid, dark = (np.array(_mpl_colour(x)) for x in (_light(c), c, _dark(c)))
    t = t[:, np.newaxis]
    first = light + (mid - light) * np.clip(t * 2, 0, 1)
    second = mid + (dark - mid) * np.clip(t * 2 - 1, 0, 1)
    return np.asarray(np.where(t < 0.5, first, second), dtype=np.float64)


def _hue(index: int) -> tuple[int, int, int]:
    return _PALETTE[index % len(_PALETTE)]


def _experiment(traj: Trajectory) -> str:
    sources = traj.meta.get("sources") or ()
    for s in sources:
        if isinstance(s, str) and s:
            return Path(s).parent.name or s
    return "?"


def _episode_name(traj: Trajectory, index: int) -> str:
    tid = traj.meta.get("task_id")
    name = str(tid) if tid else f"episode {index}"
    return f"{name} ({_experiment(traj)})"


def _time_fraction(times: FloatArray) -> FloatArray:
    t = np.asarray(times, dtype=np.float64)
    span = float(t[-1] - t[0]) if t.size else 0.0
    if span <= 0:
        return np.zeros(t.size)
    return np.asarray((t - t[0]) / span, dtype=np.float64)


def _finite(value: float | None) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return float(value)


# --- geometry ----------------------------------------------------------------------------


def tube_mesh(
    points: npt.ArrayLike, radius: npt.ArrayLike, sides: int = 16
) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """A triangle mesh of the tube of varying ``radius`` around a 3-D path.

    At every point a ring of ``sides`` vertices lies in the plane normal to the path
    (frames carried along by parallel transport, so the tube does not twist), and
    consecutive rings are joined by two triangles per side.

    Returns
    -------
    vertices : ndarray of shape (n * sides, 3)
    faces : ndarray of shape (2 * (n − 1) * sides, 3)
        Vertex indices of each triangle.

    Examples
    --------
    >>> v, f = tube_mesh([[0, 0, 0], [1, 0, 0]], [0.5, 0.5], sides=4)
    >>> v.shape, f.shape
    ((8, 3), (8, 3))
    >>> np.allclose(np.linalg.norm(v[:, 1:], axis=1), 0.5)
    True
    """
    p = np.asarray(points, dtype=np.float64)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (p.shape[0],))
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 1:
        raise UsageError(f"a tube needs 3-D points, got shape {p.shape}")
    if sides < 3:
        raise UsageError(f"a tube needs at least 3 sides, not {sides}")
    n = p.shape[0]
    tangents = np.gradient(p, axis=0) if n > 1 else np.array([[1.0, 0.0, 0.0]])
    lengths = np.linalg.norm(tangents, axis=1)
    last = np.array([1.0, 0.0, 0.0])
    for i in range(n):  # stationary stretches keep the previous direction
        if lengths[i] > 1e-12:
            last = tangents[i] / lengths[i]
        tangents[i] = last
    first = tangents[0]
    helper = np.zeros(3)
    helper[int(np.argmin(np.abs(first)))] = 1.0
    normal = np.cross(first, helper)
    normal /= np.linalg.norm(normal)
    normals = np.empty_like(p)
    for i in range(n):
        t = tangents[i]
        candidate = normal - (normal @ t) * t
        size = float(np.linalg.norm(candidate))
        if size < 1e-9:  # the path turned back on itself: start a new frame
            helper = np.zeros(3)
            helper[int(np.argmin(np.abs(t)))] = 1.0
            candidate = np.cross(t, helper)
            size = float(np.linalg.norm(candidate))
        normal = candidate / size
        normals[i] = normal
    binormals = np.cross(tangents, normals)
    angles = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    cos, sin = np.cos(angles), np.sin(angles)
    rings = p[:, np.newaxis, :] + r[:, np.newaxis, np.newaxis] * (
        cos[np.newaxis, :, np.newaxis] * normals[:, np.newaxis, :]
        + sin[np.newaxis, :, np.newaxis] * binormals[:, np.newaxis, :]
    )
    vertices = rings.reshape(-1, 3)
    ring = np.arange(n - 1)[:, np.newaxis]
    side = np.arange(sides)[np.newaxis, :]
    a = ring * sides + side
    b = ring * sides + (side + 1) % sides
    c = a + sides
    d = b + sides
    faces = np.concatenate(
        [np.stack([a, b, c], axis=-1).reshape(-1, 3), np.stack([b, d, c], axis=-1).reshape(-1, 3)]
    )
    return np.asarray(vertices, dtype=np.float64), faces.astype(np.int64)


# --- reading and matching ----------------------------------------------------------------


def _select(
    episodes: Sequence[Trajectory], task: str, frame: str, reference: str, outcome: str
) -> tuple[list[int], list[int]]:
    """Indices of the group's episodes, and of those learn would learn from (in order)."""
    from robomem.kb import task_kind
    from robomem.model import outcome_label

    group = [
        i
        for i, e in enumerate(episodes)
        if e.frame == frame and e.reference == reference and task_kind(e) == task
    ]
    chosen = [i for i in group if outcome in ("any", outcome_label(episodes[i].meta))]
    return group, chosen


def _resolve_members(
    motions: Sequence[StoredMotion],
    episodes: Sequence[Trajectory],
    group: Sequence[int],
    chosen: Sequence[int],
) -> tuple[dict[int, list[int]], list[str]]:
    """Episode indices of each motion's members (see the module docstring), and the ids
    found nowhere."""
    from robomem.metrics import dtw

    by_id: dict[str, list[int]] = {}
    for i in group:
        by_id.setdefault(str(episodes[i].meta.get("task_id", "")), []).append(i)
    learned = set(chosen)
    taken: set[int] = set()
    members: dict[int, list[int]] = {}
    missing: list[str] = []
    for motion in motions:
        st = motion.stereotype
        found: list[int] = []
        for mid in st.member_ids:
            options = [i for i in by_id.get(mid, []) if i not in found]
            if not options:
                missing.append(mid)
                continue
            preferences: tuple[Callable[[int], bool], ...] = (
                lambda i: i in learned,
                lambda i: i not in taken,
            )
            for keep in preferences:
                narrowed = [i for i in options if keep(i)]
                if narrowed:
                    options = narrowed
            if len(options) > 1:
                options.sort(key=lambda i: dtw(episodes[i].positions, st.positions))
            found.append(options[0])
        taken.update(found)
        members[motion.id] = found
    return members, missing


def held_out_tasks(
    episodes: Sequence[Trajectory], indices: Iterable[int], *, min_delta: float = 0.05
) -> list[RecallTask]:
    """A recall task for each of these episodes that moved (``|end − start| ≥ min_delta``
    metres): its first and last point, with the episode as what the robot did."""
    tasks = []
    for i in indices:
        e = episodes[i]
        if len(e) < 2:
            continue
        start, goal = np.array(e.positions[0]), np.array(e.positions[-1])
        if float(np.linalg.norm(goal - start)) < min_delta:
            continue
        failures = e.meta.get("failures") or ()
        why = f", {', '.join(map(str, failures))}" if failures else ""
        label = f"held out: {_episode_name(e, i)}, {e.meta.get('outcome', '?')}{why}"
        tasks.append(RecallTask(start=start, goal=goal, label=label, actual=e))
    return tasks


# --- timing ------------------------------------------------------------------------------


class _Clock:
    def __init__(self) -> None:
        self.stages: list[tuple[str, float, str]] = []

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.add(name, time.perf_counter() - t0)

    def add(self, name: str, seconds: float) -> None:
        for k, (stage, total, by) in enumerate(self.stages):
            if stage == name:
                self.stages[k] = (stage, total + seconds, by)
                return
        self.stages.append((name, seconds, "report"))


# --- the group's analysis ----------------------------------------------------------------


@dataclass
class _Group:
    number: int
    task: str
    frame: str
    reference: str
    motions: list[StoredMotion]
    group: list[int]
    chosen: list[int]
    members: dict[int, list[int]]
    missing: list[str]
    noise: list[int]
    held: list[int]
    k: int | None = None
    kdist: FloatArray | None = None
    kdist_index: npt.NDArray[np.intp] | None = None
    eps: float | None = None
    linkage: FloatArray | None = None
    recomputed: int | None = None
    agrees: bool | None = None
    agreement: str = ""
    min_cluster_size: int | None = None  # the one the recomputed clustering used
    labels: dict[int, int] = field(default_factory=dict)  # episode index → cluster (KB)
    noise_names: list[str] = field(default_factory=list)
    recall: list[tuple[RecallTask, Any]] = field(default_factory=list)
    rows: list[ClusterRow] = field(default_factory=list)
    recall_rows: list[RecallRow] = field(default_factory=list)


def _cluster_rows(g: _Group, episodes: Sequence[Trajectory]) -> list[ClusterRow]:
    rows = []
    for k, motion in enumerate(g.motions):
        st = motion.stereotype
        found = g.members[motion.id]
        experiments: dict[str, int] = {}
        for i in found:
            name = _experiment(episodes[i])
            experiments[name] = experiments.get(name, 0) + 1
        rows.append(
            ClusterRow(
                motion_id=motion.id,
                cluster=k,
                robot=motion.robot,
                n_members=len(st.member_ids),
                member_ids=tuple(st.member_ids),
                resolved=len(found),
                success_rate=st.success_rate,
                delta=st.delta,
                n_points=len(st),
                duration=st.duration,
                tube_mean=float(np.mean(st.tube_radius)),
                tube_max=float(np.max(st.tube_radius)),
                std_mean=float(np.mean(np.linalg.norm(st.std, axis=1))),
                method=st.method,
                experiments=dict(sorted(experiments.items())),
            )
        )
    return rows


def _recompute(
    g: _Group,
    episodes: Sequence[Trajectory],
    clusterer: Clusterer,
    min_cluster_size: int | None,
    tolerance: float,
    noise: NoisePolicy,
    clock: _Clock,
) -> None:
    """The clustering as :func:`robomem.kb.learn` computes it, the k-distances, the
    HDBSCAN hierarchy, and whether they agree with the KB."""
    from scipy.cluster.hierarchy import linkage
    from scipy.spatial.distance import squareform

    from robomem.cluster import cluster_motions, k_distances, suggest_eps
    from robomem.metrics import cdist_dtw

    chosen = [episodes[i] for i in g.chosen]
    if len(chosen) < 2:
        g.agreement = f"not recomputed: {len(chosen)} episode to learn from" + (
            " (learn stores it as a motion of its own)" if noise == "keep" and chosen else ""
        )
        return
    with clock.stage("clustering (recomputed as robomem learn)"):
        result = cluster_motions(
            chosen, clusterer=clusterer, min_cluster_size=min_cluster_size, tolerance=tolerance
        )
    labels = result.labels
    used = result.min_cluster_size
    g.min_cluster_size = used
    with clock.stage("DTW distances (for the figures)"):
        distances = np.asarray(cdist_dtw(chosen), dtype=np.float64)
    min_samples = min(used, len(chosen))
    kd = k_distances(distances, min_samples, metric="precomputed")
    order = np.argsort(kd, kind="stable")
    g.k = max(1, min_samples - 1)
    g.kdist = np.asarray(kd[order], dtype=np.float64)
    g.kdist_index = order
    if clusterer == "dbscan":
        g.eps = suggest_eps(distances, min_samples=used, metric="precomputed")
    else:
        core = kd
        reach = np.maximum(distances, np.maximum(core[:, np.newaxis], core[np.newaxis, :]))
        np.fill_diagonal(reach, 0.0)
        g.linkage = np.asarray(
            linkage(squareform(reach, checks=False), method="single"), dtype=np.float64
        )
    found = {
        frozenset(g.chosen[j] for j in np.flatnonzero(labels == label))
        for label in range(result.n_clusters)
    }
    if noise == "keep":
        found |= {frozenset([g.chosen[j]]) for j in np.flatnonzero(labels < 0).tolist()}
    g.recomputed = len(found)
    stored = {frozenset(v) for v in g.members.values()}
    g.agrees = found == stored
    settings = (
        f"{clusterer}, min_cluster_size {used}"
        + (" (automatic)" if min_cluster_size is None else "")
        + f", tolerance {tolerance:g} m, noise {noise}"
    )
    if g.agrees:
        g.agreement = (
            f"the clustering recomputed as robomem learn does ({settings}) finds the same "
            f"{len(found)} motions as the KB stores"
        )
    else:
        g.agreement = (
            f"the clustering recomputed as robomem learn does ({settings}) finds "
            f"{len(found)} motions that differ from the {len(stored)} the KB stores: the KB "
            "was learned from other episodes or with other settings; colours follow the KB"
        )


def _recall_for(
    g: _Group,
    kb: MotionKB,
    tasks: Sequence[RecallTask],
    eps_delta: float,
    robot: str | None,
) -> None:
    from robomem.metrics import dtw
    from robomem.recall import recall

    for t in tasks:
        found = recall(
            kb,
            t.start,
            t.goal,
            task=g.task,
            frame=g.frame,
            reference=g.reference,
            robot=robot,
            eps_delta=eps_delta,
            limit=5,
        )
        best = found[0] if found else None
        g.recall.append((t, best))
        delta = float(np.linalg.norm(t.goal - t.start))
        before = after = None
        if best is not None and t.actual is not None:
            before = float(dtw(best.candidate.motion.stereotype.positions, t.actual.positions))
            after = float(dtw(best.motion.positions, t.actual.positions))
        shift = None
        if best is not None:
            shift = float(best.motion.processing[-1].get("max_shift", float("nan")))
        g.recall_rows.append(
            RecallRow(
                label=t.label,
                start=(float(t.start[0]), float(t.start[1]), float(t.start[2])),
                goal=(float(t.goal[0]), float(t.goal[1]), float(t.goal[2])),
                delta=delta,
                candidates=len(found),
                motion_id=None if best is None else best.candidate.id,
                score=None if best is None else float(best.candidate.score),
                delta_difference=None if best is None else float(best.candidate.delta_difference),
                max_shift=_finite(shift),
                dtw_before=before,
                dtw_after=after,
                held_out=t.actual is not None,
            )
        )


# --- plotly figures ----------------------------------------------------------------------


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
        frac = _time_fraction(traj.times)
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


def line3d(go: Any, points: FloatArray, name: str, line: dict[str, Any], **options: Any) -> Any:
    """A plotly 3-D line through ``points`` (n, 3), with ``options`` for the trace."""
    return go.Scatter3d(
        x=points[:, 0],
        y=points[:, 1],
        z=points[:, 2],
        mode="lines",
        name=name,
        line=line,
        **options,
    )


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
                "colorscale": _scale(hue),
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
            line={"color": _rgb(hue), "width": 6, "dash": dash},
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
            color=_rgb(hue),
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
            {"color": _rgb(_dark(hue)), "width": 9},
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
            marker={"size": [5, 7], "symbol": ["circle", "diamond"], "color": _rgb(_dark(hue))},
            text=[f"{name} start", f"{name} end"],
            hoverinfo="text",
        ),
    ]


def _trajectory_figure(g: _Group, episodes: Sequence[Trajectory]) -> Any:
    import plotly.graph_objects as go

    fig = go.Figure()
    for k, motion in enumerate(g.motions):
        hue = _hue(k)
        idx = g.members[motion.id]
        legend = f"motion {motion.id}: cluster {k}, {len(idx)} episodes"
        fig.add_traces(
            _path_trace(
                go,
                [episodes[i] for i in idx],
                [_episode_name(episodes[i], i) + f", motion {motion.id}" for i in idx],
                hue,
                legend,
            )
        )
        fig.add_traces(_stereotype_traces(go, motion, hue, f"motion {motion.id}"))
    fig.add_traces(
        _path_trace(
            go,
            [episodes[i] for i in g.noise],
            [_episode_name(episodes[i], i) + ", noise" for i in g.noise],
            _GREY,
            f"noise: {len(g.noise)} episodes",
        )
    )
    held = [i for i in g.held if len(episodes[i]) > 1]
    fig.add_traces(
        _path_trace(
            go,
            [episodes[i] for i in held],
            [
                _episode_name(episodes[i], i) + f", {episodes[i].meta.get('outcome', '?')}"
                for i in held
            ],
            _RED,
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


def _dendrogram(link: FloatArray) -> dict[str, Any]:
    from scipy.cluster.hierarchy import dendrogram

    return cast(dict[str, Any], dendrogram(link, no_plot=True))


def _clustering_figure(
    g: _Group, episodes: Sequence[Trajectory], clusterer: Clusterer
) -> Any | None:
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    if g.kdist is None or g.kdist_index is None or g.k is None:
        return None
    names = [_episode_name(episodes[g.chosen[j]], g.chosen[j]) for j in g.kdist_index]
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
            line_color=_rgb(_RED),
            row=1,
            col=1,
            annotation_text=f"eps = {g.eps:.4g} (suggest_eps, as learn)",
        )
    if g.linkage is not None:
        tree = _dendrogram(g.linkage)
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
            colours.append(_rgb(_GREY if c is None else _hue(c)))
            texts.append(_episode_name(episodes[ep], ep) + ("" if c is None else f", cluster {c}"))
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


def _recall_figure(g: _Group) -> Any | None:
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
                    {"color": _rgb(_PALETTE[0]), "width": 5, "dash": "dash"},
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
                    color=_rgb(_PALETTE[2]),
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
                    {"color": _rgb(_dark(_PALETTE[2])), "width": 7},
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
                    {"color": _rgb(_GREY), "width": 3},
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
                marker={"size": 7, "symbol": ["circle", "diamond"], "color": _rgb(_RED)},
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


def _timings_figure(stages: Sequence[tuple[str, float, str]]) -> Any:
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
                "color": [
                    _rgb(_PALETTE[0] if by == "report" else _PALETTE[1]) for _, _, by in stages
                ]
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


# --- PNG figures (matplotlib, no pyplot) -------------------------------------------------


def _mpl_figure(width: float, height: float) -> MplFigure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=PNG_DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: MplFigure, path: Path) -> Path:
    fig.savefig(path, dpi=PNG_DPI, format="png")
    return path


def _mpl_path(
    ax: Any, traj: Trajectory, hue: tuple[int, int, int], width: float, style: str = "solid"
) -> None:
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    p = np.asarray(traj.positions, dtype=np.float64)
    if p.shape[0] < 2:
        return
    segments = np.stack([p[:-1], p[1:]], axis=1)
    frac = _time_fraction(traj.times)
    colours = _ramp(hue, (frac[:-1] + frac[1:]) / 2)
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
        Poly3DCollection(vertices[faces], facecolors=_mpl_colour(hue), alpha=alpha, linewidths=0)
    )


def _equal_box(ax: Any, points: FloatArray) -> None:
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-3)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))


def _trajectory_png(g: _Group, episodes: Sequence[Trajectory], path: Path) -> Path:
    from matplotlib.lines import Line2D

    fig = _mpl_figure(*_INCHES["trajectories"])
    ax: Any = fig.add_subplot(projection="3d")
    handles = []
    everything = []
    for k, motion in enumerate(g.motions):
        hue = _hue(k)
        for i in g.members[motion.id]:
            _mpl_path(ax, episodes[i], hue, 1.2)
            everything.append(episodes[i].positions)
        st = motion.stereotype
        _mpl_tube(ax, st.positions, st.tube_radius, hue)
        ax.plot(*st.positions.T, color=_mpl_colour(_dark(hue)), linewidth=3.5)
        everything.append(st.positions)
        handles.append(
            Line2D(
                [],
                [],
                color=_mpl_colour(hue),
                linewidth=3,
                label=f"motion {motion.id}: cluster {k}, {len(g.members[motion.id])} episodes",
            )
        )
    for i in g.noise:
        _mpl_path(ax, episodes[i], _GREY, 1.0)
        everything.append(episodes[i].positions)
    handles.append(Line2D([], [], color=_mpl_colour(_GREY), label=f"noise: {len(g.noise)}"))
    for i in g.held:
        if len(episodes[i]) > 1:
            _mpl_path(ax, episodes[i], _RED, 0.8, "dashed")
            everything.append(episodes[i].positions)
    handles.append(
        Line2D(
            [],
            [],
            color=_mpl_colour(_RED),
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
    return _save(fig, path)


def _clustering_png(g: _Group, clusterer: Clusterer, path: Path) -> Path:
    fig = _mpl_figure(*_INCHES["clustering"])
    assert g.kdist is not None and g.k is not None
    two = g.linkage is not None
    ax = fig.add_subplot(1, 2 if two else 1, 1)
    ax.plot(np.arange(g.kdist.size), g.kdist, "o-", label=f"{g.k}-distance (sorted)")
    if g.eps is not None:
        ax.axhline(g.eps, color=_mpl_colour(_RED), linestyle="--", label=f"eps = {g.eps:.4g}")
    ax.set_xlabel("episodes, sorted")
    ax.set_ylabel("DTW distance")
    ax.set_title(f"sorted {g.k}-distances")
    ax.legend()
    if g.linkage is not None:
        tree = _dendrogram(g.linkage)
        ax2 = fig.add_subplot(1, 2, 2)
        for xs, ys in zip(tree["icoord"], tree["dcoord"], strict=True):
            ax2.plot(xs, ys, color="#555555", linewidth=1.2)
        label_of = g.labels
        for n, leaf in enumerate(tree["leaves"]):
            c = label_of.get(g.chosen[leaf])
            ax2.plot(
                5 + 10 * n, 0, "o", color=_mpl_colour(_GREY if c is None else _hue(c)), markersize=8
            )
        ax2.set_xticks([])
        ax2.set_xlabel("episodes (KB cluster colour)")
        ax2.set_ylabel("mutual reachability (DTW)")
        ax2.set_title("HDBSCAN: mutual reachability tree")
    fig.suptitle(f"clustering: {clusterer}, min_cluster_size {g.min_cluster_size}")
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.12, top=0.82, wspace=0.2)
    return _save(fig, path)


def _recall_png(g: _Group, path: Path) -> Path:
    n = len(g.recall)
    w, h = png_size("recall", n)
    fig = _mpl_figure(w / PNG_DPI, h / PNG_DPI)
    cols = min(_RECALL_COLUMNS, n)
    rows = math.ceil(n / _RECALL_COLUMNS)
    for k, (task, best) in enumerate(g.recall):
        ax: Any = fig.add_subplot(rows, cols, k + 1, projection="3d")
        pts = [task.start[np.newaxis], task.goal[np.newaxis]]
        if best is not None:
            stored = best.candidate.motion.stereotype.positions
            after = best.motion.positions
            _mpl_tube(ax, after, best.motion.tube_radius, _PALETTE[2])
            ax.plot(*stored.T, "--", color=_mpl_colour(_PALETTE[0]), linewidth=1.8, label="stored")
            ax.plot(*after.T, color=_mpl_colour(_dark(_PALETTE[2])), linewidth=2.2, label="adapted")
            pts += [stored, after]
        if task.actual is not None:
            ax.plot(
                *task.actual.positions.T, color=_mpl_colour(_GREY), linewidth=1.2, label="robot did"
            )
            pts.append(task.actual.positions)
        ax.scatter(*np.stack([task.start, task.goal]).T, color=_mpl_colour(_RED), s=25)
        _equal_box(ax, np.concatenate(pts))
        what = f"motion {best.candidate.id}" if best is not None else "no candidate"
        label = task.label if len(task.label) <= 48 else task.label[:45] + "…"
        ax.set_title(f"{k + 1}: {what}\n{label}", fontsize=8)
        ax.tick_params(labelsize=6)
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.02, top=0.92, wspace=0.05, hspace=0.15)
    return _save(fig, path)


def _timings_png(stages: Sequence[tuple[str, float, str]], path: Path) -> Path:
    fig = _mpl_figure(*_INCHES["timings"])
    ax = fig.add_subplot(1, 1, 1)
    y = np.arange(len(stages))
    colours = [_mpl_colour(_PALETTE[0] if by == "report" else _PALETTE[1]) for _, _, by in stages]
    ax.barh(y, [t for _, t, _ in stages], color=colours)
    ax.set_yticks(y, [f"{s} ({by})" for s, _, by in stages], fontsize=8)
    ax.invert_yaxis()
    for k, (_, t, _) in enumerate(stages):
        ax.text(t, k, f" {t:.2f} s", va="center", fontsize=8)
    ax.set_xlabel("seconds")
    ax.set_title("timings")
    fig.subplots_adjust(left=0.42, right=0.95, bottom=0.14, top=0.9)
    return _save(fig, path)


# --- HTML --------------------------------------------------------------------------------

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
        hue = _rgb(_hue(r.cluster))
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


# --- the report --------------------------------------------------------------------------


def build_report(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    kb: str | os.PathLike[str] | MotionKB,
    output: str | os.PathLike[str],
    *,
    task: str | None = None,
    frame: str | None = None,
    reference: str | None = None,
    robot: str | None = None,
    clusterer: Clusterer = "hdbscan",
    min_cluster_size: int | None = None,
    tolerance: float = 0.01,
    noise: NoisePolicy = "keep",
    outcome: OutcomeFilter = "succeeded",
    recall_tasks: Sequence[RecallTask] = (),
    held_out: bool = True,
    max_held_out: int = 6,
    eps_delta: float = 0.05,
    timings: Sequence[tuple[str, float]] | Mapping[str, float] | None = None,
    title: str = "robomem report",
    memories: Sequence[str | os.PathLike[str]] | None = None,
    analysis: bool = True,
    progress: Callable[[str], None] | None = None,
) -> Report:
    """Write the report on ``episodes`` and the motion KB ``kb`` into the folder ``output``.

    Parameters
    ----------
    episodes : path or iterable of Trajectory
        The episode store the KB was learned from (or its trajectories, in store order).
    kb : path or MotionKB
        The motion KB; every stored motion (under the filters) appears in the report.
    output : path
        The folder (created once the episodes and the KB are read and found to match:
        nothing is written before); ``index.html``, ``report.json`` and the PNG files are
        written into it, other files are left alone.
    task, frame, reference, robot : str, optional
        Only the KB's motions under this key (``None``: any).
    clusterer, min_cluster_size, tolerance, noise, outcome
        The settings ``robomem learn`` was run with (:func:`robomem.kb.learn`'s
        defaults by default), for the recomputed clustering (the module docstring) and
        to tell the episodes learned from from the held-out ones.
    recall_tasks : sequence of RecallTask
        Moves to recall motions for, in every group (besides the held-out ones).
    held_out : bool
        Also recall for the start and end of each held-out episode that moved (at most
        ``max_held_out`` per group): the episodes not learned from, e.g. the failed.
    eps_delta : float
        The recall tolerance on ``|Δ − Δ'|`` (metres), as ``robomem recall --eps-delta``.
    timings : mapping or sequence of (stage, seconds), optional
        Stages measured before the report (e.g. ingest, learn), shown with its own.
    title : str
        The page's title.
    memories : sequence of path, optional
        Task logs (or folders of them) with perception results: the sightings map, the
        search areas and the companions of the analysis section.
    analysis : bool
        Add the analysis section (:mod:`robomem.report_analysis`): tasks by outcome,
        motion clusters with success rates and the stereotypical bad motions, and where
        objects are (with ``memories``).
    progress : callable, optional
        Called with the name of each step as it starts.

    Returns
    -------
    Report
    """
    from robomem.io.store import iter_episodes
    from robomem.kb import MotionKB, check_clustering

    check_clustering(clusterer, min_cluster_size, tolerance, noise)
    if outcome not in ("succeeded", "failed", "unknown", "any"):
        raise UsageError(
            f"outcome must be 'succeeded', 'failed', 'unknown' or 'any', not {outcome!r}"
        )
    if not (isinstance(eps_delta, int | float) and math.isfinite(eps_delta) and eps_delta >= 0):
        raise UsageError(f"eps_delta must be a finite number >= 0, not {eps_delta!r}")
    say = progress or (lambda _: None)
    clock = _Clock()
    before: list[tuple[str, float, str]] = []
    if timings is not None:
        items = timings.items() if isinstance(timings, Mapping) else timings
        for stage, seconds in items:
            before.append((str(stage), float(seconds), "before the report"))
    out = Path(output)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out} is not a folder; the report is written into a folder")

    say("reading episodes")
    with clock.stage("read episodes"):
        if isinstance(episodes, str | os.PathLike):
            trajs = list(iter_episodes(episodes))
            episodes_name = str(episodes)
        else:
            trajs = list(episodes)
            episodes_name = f"{len(trajs)} trajectories"
        for i, t in enumerate(trajs):
            if not isinstance(t, Trajectory):
                raise UsageError(f"episode {i} is a {type(t).__name__}, not a Trajectory")
        if not trajs:
            raise UsageError(f"{episodes_name}: no episode in it, nothing to report on")

    say("reading the KB")
    own_kb = not isinstance(kb, MotionKB)
    with clock.stage("read the KB"):
        motions_kb = MotionKB(cast(Any, kb), readonly=True) if own_kb else cast(MotionKB, kb)
    try:
        with clock.stage("read the KB"):
            summaries = motions_kb.list(task=task, frame=frame, reference=reference, robot=robot)
            stored = [motions_kb.get(s.id) for s in summaries]
        if not stored:
            what = ", ".join(
                f"{n} {v!r}"
                for n, v in (
                    ("task", task),
                    ("frame", frame),
                    ("reference", reference),
                    ("robot", robot),
                )
                if v is not None
            )
            raise UsageError(
                f"{motions_kb.path}: no stored motion"
                + (f" with {what}" if what else "")
                + " to report on"
            )
        keys = sorted({(m.task, m.frame, m.reference) for m in stored})
        groups: list[_Group] = []
        for number, (kind, fr, ref) in enumerate(keys, 1):
            say(f"group {number}: {kind}, {fr} in {ref}")
            motions = [m for m in stored if (m.task, m.frame, m.reference) == (kind, fr, ref)]
            group, chosen = _select(trajs, kind, fr, ref, outcome)
            with clock.stage("match KB members to episodes"):
                members, missing = _resolve_members(motions, trajs, group, chosen)
            clustered = {i for idx in members.values() for i in idx}
            learned = set(chosen)
            g = _Group(
                number=number,
                task=kind,
                frame=fr,
                reference=ref,
                motions=motions,
                group=group,
                chosen=chosen,
                members=members,
                missing=missing,
                noise=[i for i in chosen if i not in clustered],
                held=[i for i in group if i not in learned and i not in clustered],
            )
            g.labels = {i: k for k, m in enumerate(motions) for i in members[m.id]}
            g.noise_names = [_episode_name(trajs[i], i) for i in g.noise]
            _recompute(g, trajs, clusterer, min_cluster_size, tolerance, noise, clock)
            g.rows = _cluster_rows(g, trajs)
            tasks = list(recall_tasks)
            if held_out:
                tasks = held_out_tasks(trajs, g.held)[: max(0, max_held_out)] + tasks
            with clock.stage(f"recall ({len(tasks)} tasks)" if len(keys) == 1 else "recall"):
                _recall_for(g, motions_kb, tasks, float(eps_delta), robot)
            groups.append(g)
        if not any(idx for g in groups for idx in g.members.values()):
            named = sorted({mid for m in stored for mid in m.stereotype.member_ids})
            raise UsageError(
                f"{motions_kb.path}: none of the {len(named)} episodes its motions were "
                f"learned from (e.g. {', '.join(named[:3]) or 'none named'}) is in "
                f"{episodes_name}: give the episode store the KB was learned from"
            )
    finally:
        if own_kb:
            motions_kb.close()
    # Only now, with something to report on, is anything written.
    out.mkdir(parents=True, exist_ok=True)

    section = None
    if analysis:
        from robomem.report_analysis import build_analysis

        say("analysis: outcomes and locations")
        with clock.stage("analysis (outcomes, locations)"):
            section = build_analysis(
                trajs,
                [(g.task, g.frame, g.reference) for g in groups],
                out,
                memories=memories,
                clusterer=clusterer,
                **({} if min_cluster_size is None else {"min_cluster_size": min_cluster_size}),
            )

    say("plotly figures")
    figures: dict[str, Any] = {}
    with clock.stage("figures (plotly)"):
        for g in groups:
            figures[f"{g.number}-trajectories"] = _trajectory_figure(g, trajs)
            fig = _clustering_figure(g, trajs, clusterer)
            if fig is not None:
                figures[f"{g.number}-clustering"] = fig
            fig = _recall_figure(g)
            if fig is not None:
                figures[f"{g.number}-recall"] = fig
    say("PNG files")
    pngs: dict[str, Path] = {}
    with clock.stage("PNG files (matplotlib)"):
        for g in groups:
            name = f"{g.number}-trajectories"
            say(f"PNG files: {name}.png")
            pngs[name] = _trajectory_png(g, trajs, out / f"{name}.png")
            if g.kdist is not None:
                name = f"{g.number}-clustering"
                say(f"PNG files: {name}.png")
                pngs[name] = _clustering_png(g, clusterer, out / f"{name}.png")
            if g.recall:
                name = f"{g.number}-recall"
                say(f"PNG files: {name}.png")
                pngs[name] = _recall_png(g, out / f"{name}.png")
    if section is not None:
        pngs.update(section.pngs)
    stages = (*before, *clock.stages)
    figures["timings"] = _timings_figure(stages)
    pngs["timings"] = _timings_png(stages, out / "timings.png")

    say("writing")
    reports = tuple(_group_report(g) for g in groups)
    settings = {
        "clusterer": clusterer,
        "min_cluster_size": "auto" if min_cluster_size is None else min_cluster_size,
        "tolerance": float(tolerance),
        "noise": noise,
        "outcome": outcome,
        "eps_delta": float(eps_delta),
        "task": task,
        "frame": frame,
        "reference": reference,
        "robot": robot,
    }
    created = datetime.now(UTC).isoformat(timespec="seconds")
    kb_name = str(motions_kb.path)
    page = _page(
        title,
        created,
        episodes_name,
        kb_name,
        settings,
        groups,
        reports,
        figures,
        stages,
        pngs,
        float(eps_delta),
        section,
    )
    html_path = out / "index.html"
    html_path.write_text(page, encoding="utf-8")
    json_path = out / "report.json"
    json_path.write_text(
        json.dumps(
            _json(
                title,
                created,
                episodes_name,
                kb_name,
                settings,
                reports,
                stages,
                pngs,
                groups,
                section,
            ),
            indent=1,
            allow_nan=False,
        )
        + "\n",
        encoding="utf-8",
    )
    return Report(
        html=html_path,
        json=json_path,
        pngs=pngs,
        groups=reports,
        timings=tuple(stages),
        figures=figures,
    )


def _group_report(g: _Group) -> GroupReport:
    return GroupReport(
        number=g.number,
        task=g.task,
        frame=g.frame,
        reference=g.reference,
        episodes=len(g.group),
        learned_from=len(g.chosen),
        clusters=tuple(g.rows),
        noise=tuple(g.noise_names),
        held_out=len(g.held),
        unresolved=tuple(g.missing),
        recomputed_clusters=g.recomputed,
        agrees=g.agrees,
        agreement=g.agreement,
        k=g.k,
        k_distances=() if g.kdist is None else tuple(float(v) for v in g.kdist),
        eps=g.eps,
        recall=tuple(g.recall_rows),
    )


def _png_entry(name: str, path: Path, groups: Sequence[_Group]) -> dict[str, Any]:
    kind = name.split("-", 1)[-1]
    n = 0
    if kind == "recall":
        number = int(name.split("-", 1)[0])
        n = len(next(g for g in groups if g.number == number).recall)
    w, h = png_size(kind, n)
    return {"file": path.name, "width": w, "height": h}


def _json(
    title: str,
    created: str,
    episodes: str,
    kb: str,
    settings: Mapping[str, Any],
    reports: Sequence[GroupReport],
    stages: Sequence[tuple[str, float, str]],
    pngs: Mapping[str, Path],
    groups: Sequence[_Group],
    section: Analysis | None = None,
) -> dict[str, Any]:
    def row(r: ClusterRow) -> dict[str, Any]:
        return {
            "motion_id": r.motion_id,
            "cluster": r.cluster,
            "robot": r.robot,
            "n_members": r.n_members,
            "member_ids": list(r.member_ids),
            "resolved": r.resolved,
            "success_rate": r.success_rate,
            "delta": r.delta,
            "n_points": r.n_points,
            "duration": r.duration,
            "tube_mean": r.tube_mean,
            "tube_max": r.tube_max,
            "std_mean": r.std_mean,
            "method": r.method,
            "experiments": dict(r.experiments),
        }

    def recall_row(r: RecallRow) -> dict[str, Any]:
        return {
            "label": r.label,
            "start": list(r.start),
            "goal": list(r.goal),
            "delta": r.delta,
            "candidates": r.candidates,
            "motion_id": r.motion_id,
            "score": r.score,
            "delta_difference": r.delta_difference,
            "max_shift": r.max_shift,
            "dtw_before": r.dtw_before,
            "dtw_after": r.dtw_after,
            "held_out": r.held_out,
        }

    return {
        "title": title,
        "created": created,
        "episodes": episodes,
        "kb": kb,
        "settings": dict(settings),
        "groups": [
            {
                "number": g.number,
                "task": g.task,
                "frame": g.frame,
                "reference": g.reference,
                "episodes": g.episodes,
                "learned_from": g.learned_from,
                "held_out": g.held_out,
                "noise": len(g.noise),
                "unresolved_member_ids": list(g.unresolved),
                "recomputed_clusters": g.recomputed_clusters,
                "agrees_with_kb": g.agrees,
                "agreement": g.agreement,
                "k": g.k,
                "k_distances": list(g.k_distances),
                "eps": g.eps,
                "clusters": [row(r) for r in g.clusters],
                "recall": [recall_row(r) for r in g.recall],
            }
            for g in reports
        ],
        "timings": [{"stage": s, "seconds": t, "measured_by": by} for s, t, by in stages],
        "figures": {name: _png_entry(name, path, groups) for name, path in pngs.items()},
        "analysis": None if section is None else section.to_dict(),
    }


def _page(
    title: str,
    created: str,
    episodes: str,
    kb: str,
    settings: Mapping[str, Any],
    groups: Sequence[_Group],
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
