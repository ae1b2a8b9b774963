"""Motions clustered by shape the way :func:`robomem.learn.learn` clusters them.

:func:`cluster_motions`: a density-based clusterer on the DTW matrix (HDBSCAN, or DBSCAN
at a suggested eps), then the series that are the same motion (within a tolerance)
joined; :func:`auto_min_cluster_size`, its default cluster size; :class:`MotionClusters`,
what it found.
"""

# X (a collection of series) and D (a distance matrix) follow scikit-learn's naming.
# ruff: noqa: N803, N806

from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral, Real
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from sklearn.cluster import HDBSCAN

from robomem.errors import UsageError
from robomem.shapes.dbscan import _graph_from_matrix, dbscan_graph
from robomem.shapes.eps import _suggest_from_matrix
from robomem.shapes.metrics import cdist_dtw
from robomem.shapes.preprocess import SeriesInput, as_series

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["MotionClusters", "auto_min_cluster_size", "cluster_motions"]


def auto_min_cluster_size(n_series: int) -> int:
    """The ``min_cluster_size`` that :func:`cluster_motions` uses by default for
    ``n_series`` series: a tenth of them, at least 2 and at most 5.

    Two is what lets a robot's first few successes form motions (two episodes that
    agree are already a stereotype); 5 is the setting of the quality figures in
    ``docs/benchmarks.md`` (HDBSCAN on the labelled datasets), reached from 50 series.

    >>> [auto_min_cluster_size(n) for n in (1, 8, 24, 35, 50, 575)]
    [2, 2, 2, 3, 5, 5]
    """
    return int(min(5, max(2, n_series // 10)))


@dataclass(frozen=True)
class MotionClusters:
    """What :func:`cluster_motions` found.

    Attributes
    ----------
    labels : ndarray of shape (n_series,) of int64
        The cluster of each series, ``0, 1, …`` in the order of their first member;
        ``-1``: in no cluster (and within ``tolerance`` of no other series).
    min_cluster_size : int
        The one used (the given one, or :func:`auto_min_cluster_size`).
    clusterer_labels : ndarray of shape (n_series,) of int64
        The clusterer's own labels, before series within ``tolerance`` were joined.
    joined : int
        Series that the clusterer called noise and the tolerance put in a cluster.
    """

    labels: npt.NDArray[np.int64]
    min_cluster_size: int
    clusterer_labels: npt.NDArray[np.int64]
    joined: int

    @property
    def n_clusters(self) -> int:
        """How many clusters."""
        return int(self.labels.max(initial=-1)) + 1

    @property
    def n_noise(self) -> int:
        """Series in no cluster."""
        return int(np.sum(self.labels < 0))


def cluster_motions(
    X: SeriesInput,
    *,
    clusterer: Literal["hdbscan", "dbscan"] = "hdbscan",
    min_cluster_size: int | None = None,
    tolerance: float = 0.01,
    n_jobs: int | None = None,
    client: Client | None = None,
) -> MotionClusters:
    """Cluster motions by shape the way :func:`robomem.learn.learn` does: a density-based
    clusterer on the DTW matrix, then series that are the same motion joined.

    1. ``"hdbscan"``: scikit-learn's HDBSCAN on the full DTW matrix (as
       :class:`TrajectoryHDBSCAN`); ``"dbscan"``: :func:`dbscan_graph` at
       :func:`suggest_eps`, ``min_samples = min_cluster_size``.
    2. Two series are *the same motion* when their DTW distance is at most
       ``tolerance · √max(n, m)`` for lengths ``n`` and ``m``: then the root mean square
       of the point distances along their optimal alignment (which has at least
       ``max(n, m)`` cells) is at most ``tolerance``. Series that are the same motion
       are put in one cluster, transitively, and so are clusters that contain them.
       This is what density-based clustering cannot do alone: a set of near-identical
       repeats has no density structure above its noise, so HDBSCAN (which never reports
       a single cluster) calls every one noise, and DBSCAN at a suggested eps most.

    Parameters
    ----------
    X : series, or Trajectory objects (their positions).
    clusterer : {"hdbscan", "dbscan"}
    min_cluster_size : int, optional
        At least 2; by default :func:`auto_min_cluster_size` of the number of series.
    tolerance : float
        In the series' units (metres for positions); 0 joins only exact repeats.
    n_jobs : int, optional
        Threads of the DTW matrix; None or -1 for one per core.
    client : distributed.Client, optional
        Compute the DTW matrix on this Dask cluster
        (:func:`robomem.distributed.cdist_dtw`, the same matrix); the clustering runs
        here.

    Returns
    -------
    MotionClusters

    Examples
    --------
    Ten repeats of one reach, a millimetre apart, and one other motion. HDBSCAN alone
    splits the repeats by their noise into two clusters; they are one motion:

    >>> rng = np.random.default_rng(0)
    >>> t = np.linspace(0.0, 1.0, 40)[:, None]
    >>> reach = np.hstack([t, 0.2 * np.sin(np.pi * t), 0.5 - 0.2 * t])
    >>> X = [reach + 1e-3 * rng.standard_normal(reach.shape) for _ in range(10)]
    >>> found = cluster_motions([*X, reach[::-1]])
    >>> found.labels.tolist(), found.clusterer_labels.max() + 1
    ([0, 0, 0, 0, 0, 0, 0, 0, 0, 0, -1], np.int64(2))
    """
    if clusterer not in ("hdbscan", "dbscan"):
        raise UsageError(f"clusterer must be 'hdbscan' or 'dbscan', not {clusterer!r}")
    if not isinstance(tolerance, Real) or isinstance(tolerance, bool) or not tolerance >= 0:
        raise UsageError(f"tolerance must be a number >= 0, not {tolerance!r}")
    series = as_series(X)
    n = len(series)
    if min_cluster_size is None:
        min_cluster_size = auto_min_cluster_size(n)
    if isinstance(min_cluster_size, bool) or not isinstance(min_cluster_size, Integral):
        raise UsageError(f"min_cluster_size must be an integer >= 2, not {min_cluster_size!r}")
    if min_cluster_size < 2:
        raise UsageError(f"min_cluster_size must be an integer >= 2, not {min_cluster_size}")
    mcs = int(min_cluster_size)
    if n < 2:
        none = np.full(n, -1, dtype=np.int64)
        return MotionClusters(none, mcs, none.copy(), 0)
    if client is not None:
        import robomem.shapes.distributed as distributed

        D = distributed.cdist_dtw(series, client=client)
    else:
        D = np.asarray(cdist_dtw(series, n_jobs=n_jobs), dtype=np.float64)
    if clusterer == "hdbscan":
        found = HDBSCAN(min_cluster_size=min(mcs, n), metric="precomputed", copy=True).fit(D)
        first = np.asarray(found.labels_, dtype=np.int64)
    else:
        eps = _suggest_from_matrix(D, mcs, "silhouette", 50)
        first, _ = dbscan_graph(_graph_from_matrix(D, eps), mcs)
    lengths = np.array([s.shape[0] for s in series], dtype=np.float64)
    limit = tolerance * np.sqrt(np.maximum.outer(lengths, lengths))
    same = limit >= D
    np.fill_diagonal(same, False)
    # Nodes 0..n-1 are the series, n.. the clusterer's clusters; a series is linked to its
    # cluster and to every series that is the same motion.
    k = int(first.max(initial=-1)) + 1
    rows, cols = np.nonzero(same)
    member = np.flatnonzero(first >= 0)
    rows = np.concatenate([rows, member])
    cols = np.concatenate([cols, n + first[member]])
    graph = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n + k, n + k))
    _, component = connected_components(graph, directed=False)
    component = component[:n]
    sizes = np.bincount(component)
    clustered = (first >= 0) | (sizes[component] >= 2)
    labels = np.full(n, -1, dtype=np.int64)
    renumber: dict[int, int] = {}
    for i in np.flatnonzero(clustered).tolist():
        labels[i] = renumber.setdefault(int(component[i]), len(renumber))
    joined = int(np.sum((first < 0) & (labels >= 0)))
    return MotionClusters(labels, mcs, first, joined)
