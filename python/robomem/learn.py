"""Learning: episodes become the stereotypes of a motion KB.

:func:`learn` fills a KB (:class:`~robomem.kb.MotionKB`) from an episode store: episodes
grouped by task kind, frame and reference, clustered by shape, each cluster averaged into
a stereotype and stored.

:func:`group_episodes` does the grouping (by :func:`task_kind`, frame and reference, and
by outcome), :func:`robomem.shapes.clustering.cluster_motions` the clustering and
:func:`robomem.average.stereotype` the averaging; :func:`check_clustering` checks the
clustering's settings (the report and the outcome analysis cluster as learn does). What
learn did, group by group, is a :class:`LearnReport` of :class:`LearnedGroup`.

This module sits above the store (:mod:`robomem.kb`), the clustering
(:mod:`robomem.shapes`) and the averaging (:mod:`robomem.average`): it uses them, and
none of them imports it.
"""

from __future__ import annotations

import builtins
import math
import os
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

from robomem.errors import UsageError
from robomem.kb import MotionEntry, MotionKB, StoredMotion
from robomem.kb.codec import _key_text
from robomem.model import Stereotype, Trajectory

if TYPE_CHECKING:
    from distributed import Client

__all__ = [
    "Clusterer",
    "LearnReport",
    "LearnedGroup",
    "NoisePolicy",
    "OutcomeFilter",
    "check_clustering",
    "group_episodes",
    "learn",
    "task_kind",
]


def task_kind(trajectory: Trajectory) -> str:
    """The task kind of an episode: ``meta["context"]`` (CRAM's ``taskContext``, e.g.
    ``GRASP``) when it is a non-empty string, else ``meta["task_type"]``, else ``""``."""
    for key in ("context", "task_type"):
        value = trajectory.meta.get(key)
        if isinstance(value, str) and value:
            return value
    return ""


@dataclass(frozen=True)
class LearnedGroup:
    """What :func:`learn` did with one group of episodes (one task kind, frame, reference).

    Attributes
    ----------
    task, frame, reference : str
        The group's key.
    episodes : int
        Its episodes.
    clusters : int
        How many clusters were found (each became one stored motion).
    noise : int
        Episodes in no cluster: each stored as a motion of its own when ``noise="keep"``
        (then ``singles == noise``), else not learned from.
    stored : tuple of int
        The ids of the stored motions: the clusters' in cluster order, then the
        one-member motions.
    skipped : str or None
        Why nothing was stored from the group, or None.
    singles : int
        How many of ``stored`` are motions of one episode.
    min_cluster_size : int
        The one used (given, or :func:`robomem.shapes.clustering.auto_min_cluster_size`).
    """

    task: str
    frame: str
    reference: str
    episodes: int
    clusters: int
    noise: int
    stored: tuple[int, ...]
    skipped: str | None = None
    singles: int = 0
    min_cluster_size: int = 0


@dataclass(frozen=True)
class LearnReport:
    """The outcome of :func:`learn`: one entry a group, and the episodes left out."""

    groups: tuple[LearnedGroup, ...]
    ignored: Mapping[str, int] = field(default_factory=dict)

    @property
    def stored(self) -> tuple[int, ...]:
        """Every id stored, in order."""
        return tuple(i for g in self.groups for i in g.stored)


Clusterer = Literal["hdbscan", "dbscan"]
OutcomeFilter = Literal["succeeded", "failed", "unknown", "any"]


NoisePolicy = Literal["keep", "drop"]


def check_clustering(
    clusterer: object,
    min_cluster_size: object,
    tolerance: object = 0.0,
    noise: object = "keep",
) -> None:
    """Raise :class:`~robomem.errors.UsageError` unless ``clusterer`` is ``"hdbscan"`` or
    ``"dbscan"``, ``min_cluster_size`` None or an integer of at least 2, ``tolerance`` a
    number of at least 0 and ``noise`` ``"keep"`` or ``"drop"``."""
    if min_cluster_size is not None:
        if isinstance(min_cluster_size, bool) or not isinstance(min_cluster_size, int):
            raise UsageError(f"min_cluster_size must be an integer >= 2, not {min_cluster_size!r}")
        if min_cluster_size < 2:
            raise UsageError(f"min_cluster_size must be an integer >= 2, not {min_cluster_size}")
    if clusterer not in ("hdbscan", "dbscan"):
        raise UsageError(f"clusterer must be 'hdbscan' or 'dbscan', not {clusterer!r}")
    if (
        isinstance(tolerance, bool)
        or not isinstance(tolerance, int | float)
        or not math.isfinite(tolerance)
        or tolerance < 0
    ):
        raise UsageError(f"tolerance must be a finite number >= 0 (metres), not {tolerance!r}")
    if noise not in ("keep", "drop"):
        raise UsageError(f"noise must be 'keep' or 'drop', not {noise!r}")


def group_episodes(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    *,
    task: str | None = None,
    frame: str | None = None,
    reference: str | None = None,
    outcome: OutcomeFilter = "any",
) -> tuple[dict[tuple[str, str, str], list[Trajectory]], dict[str, int]]:
    """Episodes grouped by (task kind, frame, reference), and those left out by reason.

    Parameters
    ----------
    episodes : path-like or iterable of Trajectory
        An episode store folder (read with the frame and reference as filters) or
        trajectories.
    task, frame, reference : str, optional
        Only episodes of this task kind (:func:`task_kind`), frame and reference.
    outcome : {"succeeded", "failed", "unknown", "any"}
        Only episodes of this outcome (:func:`robomem.model.outcome_label` of their
        meta: ``"unknown"`` when it records none, e.g. episodes cut by time windows).

    Returns
    -------
    groups : dict of (str, str, str) to list of Trajectory
        In input order within a group.
    ignored : dict of str to int
        Reason → episodes left out (another frame or reference, task kind or outcome,
        ``"outcome unknown"`` apart from the other outcomes, or no task kind, frame or
        reference to group by).

    Raises
    ------
    UsageError
        If an item is not a Trajectory.
    """
    from robomem.io.store import iter_episodes
    from robomem.model import outcome_label

    if isinstance(episodes, str | os.PathLike):
        where: dict[str, str] = {}
        if frame is not None:
            where["frame"] = frame
        if reference is not None:
            where["reference"] = reference
        source: Iterable[Trajectory] = iter_episodes(episodes, where=where)
    else:
        source = episodes
    groups: dict[tuple[str, str, str], list[Trajectory]] = defaultdict(list)
    ignored: dict[str, int] = defaultdict(int)
    for i, traj in enumerate(source):
        if not isinstance(traj, Trajectory):
            raise UsageError(f"episode {i} is a {type(traj).__name__}, not a Trajectory")
        kind = task_kind(traj)
        if (frame is not None and traj.frame != frame) or (
            reference is not None and traj.reference != reference
        ):
            ignored["other frame or reference"] += 1
        elif task is not None and kind != task:
            ignored["other task kind"] += 1
        elif outcome != "any" and (label := outcome_label(traj.meta)) != outcome:
            ignored["outcome unknown" if label == "unknown" else f"outcome not {outcome}"] += 1
        elif not kind or not traj.frame or not traj.reference:
            ignored["no task kind, frame or reference"] += 1
        else:
            groups[(kind, traj.frame, traj.reference)].append(traj)
    return dict(groups), dict(ignored)


def learn(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    kb: MotionKB,
    *,
    task: str | None = None,
    frame: str | None = None,
    reference: str | None = None,
    robot: str = "",
    method: Literal["union", "stretch", "dba", "warp", "curve"] | None = None,
    clusterer: Clusterer = "hdbscan",
    min_cluster_size: int | None = None,
    tolerance: float = 0.01,
    noise: NoisePolicy = "keep",
    outcome: OutcomeFilter = "succeeded",
    on_stored: Callable[[StoredMotion, int, int], None] | None = None,
    on_group: Callable[[LearnedGroup], None] | None = None,
    on_groups: Callable[[int], None] | None = None,
    client: Client | None = None,
) -> LearnReport:
    """Learn stereotypes from episodes into ``kb``.

    The episodes (an episode store folder, or trajectories) of the chosen ``outcome``
    are grouped by task kind (:func:`task_kind`), frame and reference, and each group is
    clustered by DTW shape with :func:`robomem.shapes.clustering.cluster_motions`: ``"hdbscan"``
    (the best label-free default of ``docs/benchmarks.md``) or ``"dbscan"`` at
    :func:`~robomem.shapes.eps.suggest_eps`, then episodes that are the same motion (at
    most ``tolerance`` metres apart, root mean square along their alignment) joined in
    one cluster. Each cluster is averaged (:func:`robomem.average.stereotype` with
    ``method``, by default :data:`robomem.average.DEFAULT_METHOD`) and stored with the
    members' ``meta["sources"]`` as its sources, a group's motions in one transaction
    (a learn stopped in the middle leaves whole groups, never part of one). Episodes in no
    cluster are, with ``noise="keep"`` (the default), stored as motions of one member
    each (``n_members == 1`` in :meth:`MotionKB.list`): a robot's first successes are
    worth recalling before any of them repeats. Callbacks (for progress):
    ``on_groups(number of groups)`` once the episodes are read,
    ``on_stored(motion, cluster label or -1 for a one-member motion, member count)``
    for each motion once its group is committed, and ``on_group(LearnedGroup)`` after
    each group.

    Parameters
    ----------
    task, frame, reference : str, optional
        Only episodes of this task kind, frame, reference.
    robot : str
        The robot key to store under.
    min_cluster_size : int, optional
        The fewest episodes of a cluster (at least 2); by default
        :func:`robomem.shapes.clustering.auto_min_cluster_size` of the group's size (2 below 30
        episodes, up to 5 from 50).
    tolerance : float
        Episodes this close (metres, RMS along the DTW alignment) are one motion.
    noise : {"keep", "drop"}
        What becomes of episodes in no cluster.
    outcome : {"succeeded", "failed", "unknown", "any"}
        Which episodes to learn from, by outcome (:func:`group_episodes`; ``"any"``:
        all). Episodes of an unknown outcome left out are counted as ``"outcome
        unknown"``.
    client : distributed.Client, optional
        Run on this Dask cluster (the ``dask`` extra): each group's DTW matrix in blocks
        on the workers (:func:`robomem.distributed.cdist_dtw`, the same matrix), and the
        averaging of each of its clusters as a task; the clustering and every write to
        ``kb`` stay in this process. The same motions are stored, in the same order.

    Returns
    -------
    LearnReport
        Per group: episodes, clusters, noise, the stored ids (and why nothing was stored,
        if so); the episodes left out by reason.
    """
    from robomem.average import DEFAULT_METHOD, stereotype
    from robomem.shapes.clustering import cluster_motions

    check_clustering(clusterer, min_cluster_size, tolerance, noise)
    if outcome not in ("succeeded", "failed", "unknown", "any"):
        raise UsageError(
            f"outcome must be 'succeeded', 'failed', 'unknown' or 'any', not {outcome!r}"
        )
    robot = _key_text(robot, "robot", empty=True)
    groups, ignored = group_episodes(
        episodes, task=task, frame=frame, reference=reference, outcome=outcome
    )
    if on_groups is not None:
        on_groups(len(groups))

    chosen_method = DEFAULT_METHOD if method is None else method

    def averaged(sets: Sequence[Sequence[Trajectory]]) -> builtins.list[Stereotype]:
        if client is None:
            return [stereotype(chosen, chosen_method) for chosen in sets]
        from robomem.distributed import on_worker

        cluster: Any = client  # distributed's API is untyped
        futures = [
            cluster.submit(on_worker, stereotype, c, chosen_method, pure=False) for c in sets
        ]
        try:
            return builtins.list(cluster.gather(futures))
        finally:
            cluster.cancel(futures)

    def store(
        sets: Sequence[Sequence[Trajectory]], key: tuple[str, str, str], marks: Sequence[int]
    ) -> builtins.list[int]:
        """A group's motions in one transaction (all of them or none), then reported."""
        kind, fr, ref = key
        entries: builtins.list[MotionEntry] = []
        for st, chosen in zip(averaged(sets), sets, strict=True):
            sources: dict[str, None] = {}
            for m in chosen:
                for s in m.meta.get("sources", ()) or ():
                    if isinstance(s, str):
                        sources[s] = None
            entries.append(
                MotionEntry(
                    stereotype=st,
                    task=kind,
                    frame=fr,
                    reference=ref,
                    robot=robot,
                    sources=builtins.list(sources),
                )
            )
        ids = kb.add_many(entries) if entries else []
        if on_stored is not None:
            for new_id, chosen, label in zip(ids, sets, marks, strict=True):
                on_stored(kb.get(new_id), label, len(chosen))
        return ids

    report = []
    for key, members in sorted(groups.items()):
        found = cluster_motions(
            members,
            clusterer=clusterer,
            min_cluster_size=min_cluster_size,
            tolerance=tolerance,
            client=client,
        )
        labels = found.labels.tolist()
        clusters = [
            [m for m, k in zip(members, labels, strict=True) if k == label]
            for label in range(found.n_clusters)
        ]
        alone = [[m] for m, k in zip(members, labels, strict=True) if k < 0]
        sets = clusters + (alone if noise == "keep" else [])
        marks = [*range(found.n_clusters), *([-1] * (len(sets) - found.n_clusters))]
        stored = store(sets, key, marks)
        singles = stored[found.n_clusters :]
        why = None
        if not stored:
            why = (
                f"no cluster of {found.min_cluster_size} or more among {len(members)} "
                f"episodes, and noise dropped"
            )
        group = LearnedGroup(
            *key,
            episodes=len(members),
            clusters=found.n_clusters,
            noise=found.n_noise,
            stored=tuple(stored),
            skipped=why,
            singles=len(singles),
            min_cluster_size=found.min_cluster_size,
        )
        report.append(group)
        if on_group is not None:
            on_group(group)
    return LearnReport(groups=tuple(report), ignored=dict(ignored))
