"""Motions related to outcomes: :func:`motion_outcomes`.

The motions of one task kind clustered by shape, each cluster with its success rate and
Wilson interval, the failed attempts averaged into stereotypical bad motions, and the
clusters compared with the overall rate (steps 1 to 5 of ``docs/outcomes.md``).
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable, Sequence
from typing import Literal

import numpy as np

from robomem.analysis.outcomes.clustering import _check_shape_params, _labels, _shape_clusters
from robomem.analysis.outcomes.episodes import collect_episodes
from robomem.analysis.outcomes.motions import FailureMotion, MotionCluster, MotionOutcomes
from robomem.analysis.outcomes.rates import SuccessRate, success_rate, wilson_interval
from robomem.analysis.outcomes.series import _series_of
from robomem.analysis.outcomes.terms import (
    MIN_REACH,
    NOISE,
    NONE,
    ORIENTATION_SCALE,
    Clusterer,
    Shape,
    Verdict,
)
from robomem.model import Trajectory


def _count_failures(escaped: Iterable[tuple[str, ...]]) -> dict[str, int]:
    counts: Counter[str] = Counter()
    for classes in escaped:
        for name in classes or ("",):
            counts[name] += 1
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def motion_outcomes(
    episodes: str | os.PathLike[str] | Iterable[Trajectory],
    *,
    task: str | None = None,
    frame: str | None = None,
    reference: str | None = None,
    min_reach: float = MIN_REACH,
    clusterer: Clusterer = "hdbscan",
    min_cluster_size: int = 3,
    method: Literal["union", "stretch", "dba", "warp", "curve"] = "warp",
    confidence: float = 0.95,
    shape: Shape | None = None,
    orientation_scale: float = ORIENTATION_SCALE,
) -> MotionOutcomes:
    """Cluster the motions of one task kind and relate the clusters to outcomes.

    The steps and definitions are in ``docs/outcomes.md``.

    Parameters
    ----------
    episodes : path-like or iterable of Trajectory
        An episode store folder, or trajectories. After the filters below they must be
        of one (task kind, frame, reference).
    task, frame, reference : str, optional
        Only episodes of this task kind, moving frame, reference frame.
    min_reach : float
        Metres; an episode of smaller reach did not move (default :data:`MIN_REACH`).
    clusterer : {"hdbscan", "dbscan"}
        As :func:`robomem.learn.learn`.
    min_cluster_size : int
        At least 2; fewer episodes than this are not clustered.
    method : {"union", "stretch", "dba", "warp", "curve"}
        How clusters are averaged (:func:`robomem.average.stereotype`). By default
        ``"warp"``, the method the figures of ``docs/benchmarks.md`` for this analysis
        were measured with (the library's default is now ``"curve"``).
    confidence : float
        Of the Wilson intervals.
    shape : {"pose", "positions"}, optional
        What DTW compares (``docs/outcomes.md``); by default ``"pose"`` when every
        episode that moved has orientations, else ``"positions"``.
    orientation_scale : float
        ``ℓ`` of ``shape="pose"``, metres (> 0).

    Returns
    -------
    MotionOutcomes

    Raises
    ------
    UsageError
        No episodes, episodes of several groups, repeated episode ids, bad parameters,
        ``shape="pose"`` for episodes without orientations.
    """
    from robomem.average import stereotype
    from robomem.shapes.metrics import cdist_dtw

    _check_shape_params(clusterer, min_cluster_size, min_reach, shape, orientation_scale)
    wilson_interval(1, 1, confidence)  # validates the confidence
    group = collect_episodes(episodes, task=task, frame=frame, reference=reference)
    kind, fr, ref = group.task, group.frame, group.reference
    ignored = Counter(group.ignored)
    ids = [e.id for e in group.episodes]
    verdicts = [(e.succeeded, e.failures, e.escaped) for e in group.episodes]
    kept = [e.trajectory for e in group.episodes]

    def rate_of(indices: Sequence[int]) -> SuccessRate:
        return success_rate(sum(verdicts[i][0] for i in indices), len(indices), confidence)

    def failures_of(indices: Sequence[int]) -> dict[str, int]:
        return _count_failures(verdicts[i][2] for i in indices if not verdicts[i][0])

    shapes = _shape_clusters(
        kept, ids, min_reach, clusterer, min_cluster_size, method, shape, orientation_scale
    )
    use, series, reaches, moved, still = (
        shapes.shape,
        shapes.series,
        shapes.reaches,
        shapes.moved,
        shapes.still,
    )
    labels: dict[str, str] = {ids[i]: NONE for i in still}
    overall = rate_of(moved) if moved else None
    total = rate_of(range(len(kept)))

    def verdict_of(rate: SuccessRate) -> Verdict:
        if overall is None:
            return "within"
        if rate.high < overall.rate:
            return "below"
        if rate.low > overall.rate:
            return "above"
        return "within"

    def median_reach(indices: Sequence[int]) -> float:
        return float(np.median([reaches[i] for i in indices])) if indices else 0.0

    skipped = shapes.skipped
    clusters: list[MotionCluster] = []
    for label, chosen, st, radius in shapes.clusters:
        rate = rate_of(chosen)
        name = str(label + 1)  # counted from 1, as the KB's motions
        clusters.append(
            MotionCluster(
                name,
                tuple(ids[i] for i in chosen),
                rate,
                failures_of(chosen),
                verdict_of(rate),
                st,
                radius,
                median_reach(chosen),
            )
        )
        for i in chosen:
            labels[ids[i]] = name
    noise = shapes.noise
    if noise:
        rate = rate_of(noise)
        clusters.append(
            MotionCluster(
                NOISE,
                tuple(ids[i] for i in noise),
                rate,
                failures_of(noise),
                verdict_of(rate),
                reach=median_reach(noise),
            )
        )
        for i in noise:
            labels[ids[i]] = NOISE
    did_not_move = None
    if still:
        did_not_move = MotionCluster(
            NONE,
            tuple(ids[i] for i in still),
            rate_of(still),
            failures_of(still),
            "within",
            reach=median_reach(still),
        )

    # The failed attempts that moved, clustered and averaged on their own.
    failed = [i for i in moved if not verdicts[i][0]]
    failure_motions: list[FailureMotion] = []
    failures_skipped: str | None = None
    failure_noise: list[str] = []
    if len(failed) < min_cluster_size:
        failures_skipped = (
            f"{len(failed)} failed attempts that moved, fewer than min_cluster_size "
            f"{min_cluster_size}"
        )
        failure_noise = [ids[i] for i in failed]
    else:
        flabels = _labels(
            [series[i] for i in failed], clusterer, min_cluster_size, single=True
        ).tolist()
        refs = [c for c in clusters if c.stereotype is not None]
        for n, label in enumerate(sorted({int(k) for k in flabels if k >= 0})):
            chosen = [failed[j] for j, k in enumerate(flabels) if k == label]
            st = stereotype([kept[i] for i in chosen], method)
            distances: dict[str, float] = {}
            if refs:
                row = cdist_dtw(
                    [_series_of(st, use, orientation_scale)],
                    [
                        _series_of(c.stereotype, use, orientation_scale)
                        for c in refs
                        if c.stereotype
                    ],
                )[0]
                distances = {c.label: float(d) for c, d in zip(refs, row, strict=True)}
            failure_motions.append(
                FailureMotion(
                    f"F{n + 1}", tuple(ids[i] for i in chosen), failures_of(chosen), st, distances
                )
            )
        failure_noise = [ids[failed[j]] for j, k in enumerate(flabels) if k < 0]
        if not failure_motions:
            failures_skipped = "the clusterer found no cluster among the failed attempts"

    return MotionOutcomes(
        task=kind,
        frame=fr,
        reference=ref,
        clusters=tuple(clusters),
        did_not_move=did_not_move,
        overall=overall,
        total=total,
        failure_motions=tuple(failure_motions),
        failure_noise=tuple(failure_noise),
        labels={ident: labels[ident] for ident in ids},
        skipped=skipped,
        failures_skipped=failures_skipped,
        ignored=dict(ignored),
        min_reach=float(min_reach),
        clusterer=clusterer,
        min_cluster_size=min_cluster_size,
        method=method,
        confidence=float(confidence),
        shape=use,
        orientation_scale=float(orientation_scale),
        members=tuple((labels[ids[i]], series[i]) for i in moved),
    )
