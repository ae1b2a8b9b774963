"""What the report computes for each group of episodes (task kind, frame, reference).

:class:`Group` gathers it while :func:`robomem.report.build_report` runs: the group's
episodes and those learned from (:func:`select_group`), the KB's members matched to
episodes (:func:`resolve_members`, by the rules of the :mod:`robomem.report` docstring),
the clustering recomputed as learn does it (:func:`recompute`), the cluster table's rows
(:func:`cluster_rows`) and the recall examples (:func:`held_out_tasks`,
:func:`recall_for`); :func:`group_report` turns it into the :class:`GroupReport` it
returns. :class:`Clock` times the stages.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from robomem.model import Trajectory
from robomem.report.model import (
    Clusterer,
    ClusterRow,
    GroupReport,
    NoisePolicy,
    RecallRow,
    RecallTask,
)

if TYPE_CHECKING:
    from robomem.kb import MotionKB, StoredMotion

FloatArray = npt.NDArray[np.float64]


def _experiment(traj: Trajectory) -> str:
    sources = traj.meta.get("sources") or ()
    for s in sources:
        if isinstance(s, str) and s:
            return Path(s).parent.name or s
    return "?"


def episode_name(traj: Trajectory, index: int) -> str:
    tid = traj.meta.get("task_id")
    name = str(tid) if tid else f"episode {index}"
    return f"{name} ({_experiment(traj)})"


def _finite(value: float | None) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return float(value)


# --- reading and matching ----------------------------------------------------------------


def select_group(
    episodes: Sequence[Trajectory], task: str, frame: str, reference: str, outcome: str
) -> tuple[list[int], list[int]]:
    """Indices of the group's episodes, and of those learn would learn from (in order)."""
    from robomem.learn import task_kind
    from robomem.model import outcome_label

    group = [
        i
        for i, e in enumerate(episodes)
        if e.frame == frame and e.reference == reference and task_kind(e) == task
    ]
    chosen = [i for i in group if outcome in ("any", outcome_label(episodes[i].meta))]
    return group, chosen


def resolve_members(
    motions: Sequence[StoredMotion],
    episodes: Sequence[Trajectory],
    group: Sequence[int],
    chosen: Sequence[int],
) -> tuple[dict[int, list[int]], list[str]]:
    """Episode indices of each motion's members (see :mod:`robomem.report`), and the ids
    found nowhere."""
    from robomem.shapes.metrics import dtw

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
        label = f"held out: {episode_name(e, i)}, {e.meta.get('outcome', '?')}{why}"
        tasks.append(RecallTask(start=start, goal=goal, label=label, actual=e))
    return tasks


# --- timing ------------------------------------------------------------------------------


class Clock:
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
class Group:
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


def cluster_rows(g: Group, episodes: Sequence[Trajectory]) -> list[ClusterRow]:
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


def recompute(
    g: Group,
    episodes: Sequence[Trajectory],
    clusterer: Clusterer,
    min_cluster_size: int | None,
    tolerance: float,
    noise: NoisePolicy,
    clock: Clock,
) -> None:
    """The clustering as :func:`robomem.learn.learn` computes it, the k-distances, the
    HDBSCAN hierarchy, and whether they agree with the KB."""
    from scipy.cluster.hierarchy import linkage
    from scipy.spatial.distance import squareform

    from robomem.shapes.clustering import cluster_motions
    from robomem.shapes.eps import k_distances, suggest_eps
    from robomem.shapes.metrics import cdist_dtw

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


def recall_for(
    g: Group,
    kb: MotionKB,
    tasks: Sequence[RecallTask],
    eps_delta: float,
    robot: str | None,
) -> None:
    from robomem.recall import recall
    from robomem.shapes.metrics import dtw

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


def group_report(g: Group) -> GroupReport:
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
