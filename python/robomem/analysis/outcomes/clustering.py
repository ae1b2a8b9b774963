"""Motions clustered by shape: steps 1 to 3 of ``docs/outcomes.md``.

:func:`_shape_clusters` splits the episodes into those that did not move and those
that did, clusters the latter by DTW with the clusterer :func:`robomem.learn.learn`
uses (:func:`_labels`) and averages each cluster into its stereotype and radius;
:func:`motion_outcomes` and :func:`motion_clusters` build on it, after
:func:`_check_shape_params` has checked their parameters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from robomem.analysis.outcomes.series import _series_of, reach
from robomem.analysis.outcomes.terms import Clusterer, FloatArray, Shape
from robomem.errors import UsageError
from robomem.model import Trajectory

if TYPE_CHECKING:
    from robomem.model import Stereotype


def _labels(
    members: Sequence[FloatArray],
    clusterer: Clusterer,
    min_cluster_size: int,
    *,
    single: bool = False,
) -> npt.NDArray[np.int64]:
    # The clusterers robomem.learn.learn uses; ``single`` lets HDBSCAN find one cluster.
    from robomem.shapes.eps import suggest_eps
    from robomem.shapes.estimators import TrajectoryDBSCAN, TrajectoryHDBSCAN

    if clusterer == "hdbscan":
        fitted = TrajectoryHDBSCAN(
            min_cluster_size=min_cluster_size, allow_single_cluster=single
        ).fit(members)
    else:
        eps = suggest_eps(members, min_samples=min_cluster_size)
        fitted = TrajectoryDBSCAN(eps=eps, min_samples=min_cluster_size).fit(members)
    return np.asarray(fitted.labels_, dtype=np.int64)


def _check_shape_params(
    clusterer: object,
    min_cluster_size: object,
    min_reach: object,
    shape: object,
    orientation_scale: object,
) -> None:
    from robomem.learn import check_clustering

    check_clustering(clusterer, min_cluster_size)
    if not (isinstance(min_reach, float | int) and math.isfinite(min_reach) and min_reach >= 0):
        raise UsageError(f"min_reach must be a number >= 0 (metres), not {min_reach!r}")
    if shape not in (None, "pose", "positions"):
        raise UsageError(f"shape must be 'pose' or 'positions', not {shape!r}")
    if isinstance(orientation_scale, bool) or not (
        isinstance(orientation_scale, float | int)
        and math.isfinite(orientation_scale)
        and orientation_scale > 0
    ):
        raise UsageError(
            f"orientation_scale must be a number > 0 (metres), not {orientation_scale!r}"
        )


@dataclass(frozen=True)
class _Shapes:
    """Steps 1 to 3 of ``docs/outcomes.md``, on episodes by index."""

    shape: Shape
    series: dict[int, FloatArray]
    reaches: list[float]
    moved: list[int]
    still: list[int]
    clusters: list[tuple[int, list[int], Stereotype, float]]  # label, members, average, radius
    noise: list[int]
    skipped: str | None


def _shape_clusters(
    kept: Sequence[Trajectory],
    ids: Sequence[str],
    min_reach: float,
    clusterer: Clusterer,
    min_cluster_size: int,
    method: Literal["union", "stretch", "dba", "warp", "curve"],
    shape: Shape | None,
    orientation_scale: float,
) -> _Shapes:
    from robomem.average import stereotype
    from robomem.shapes.metrics import dtw

    reaches = [reach(t) for t in kept]
    moved = [i for i, r in enumerate(reaches) if r >= min_reach]
    still = [i for i, r in enumerate(reaches) if r < min_reach]
    use: Shape
    if shape is None:
        use = "pose" if all(kept[i].orientations is not None for i in moved) else "positions"
    else:
        use = shape
        lacking = [ids[i] for i in moved if kept[i].orientations is None]
        if use == "pose" and lacking:
            raise UsageError(
                f"shape='pose' needs orientations; {len(lacking)} episodes have none "
                f"(e.g. {lacking[0]!r}): use shape='positions'"
            )
    series = {i: _series_of(kept[i], use, orientation_scale) for i in moved}
    skipped: str | None = None
    if len(moved) < min_cluster_size:
        skipped = f"{len(moved)} moving episodes, fewer than min_cluster_size {min_cluster_size}"
        raw = np.full(len(moved), -1, dtype=np.int64)
    else:
        raw = _labels([series[i] for i in moved], clusterer, min_cluster_size)
    clusters: list[tuple[int, list[int], Stereotype, float]] = []
    for label in sorted({int(k) for k in raw.tolist() if k >= 0}):
        chosen = [moved[j] for j, k in enumerate(raw.tolist()) if k == label]
        st = stereotype([kept[i] for i in chosen], method)
        centre = _series_of(st, use, orientation_scale)
        radius = max(dtw(series[i], centre) for i in chosen)
        clusters.append((label, chosen, st, float(radius)))
    noise = [moved[j] for j, k in enumerate(raw.tolist()) if k < 0]
    return _Shapes(use, series, reaches, moved, still, clusters, noise, skipped)
