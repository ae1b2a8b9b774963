"""Clustering trajectories by shape, on DTW distances: scikit-learn estimators.

The estimators take a collection of series (a sequence of arrays of shape
``(n_points_i, d)`` of any lengths, or :class:`~robomem.model.Trajectory` objects, or a
3-D array; a 2-D array of shape ``(n_samples, n_features)`` is ``n_samples`` univariate
series, see :func:`robomem.preprocess.as_series`), optionally preprocess them
(``preprocess=``, e.g. :class:`robomem.preprocess.Preprocess`), and cluster them by
their DTW distances from :mod:`robomem.metrics` (band ``sakoe_chiba_radius``, dimension
``weights``). Noise is label ``-1``.

**DBSCAN on the ε-graph** (:class:`TrajectoryDBSCAN`, :func:`dbscan_graph`). Let ``N(i)``
be the series within DTW distance ``eps`` of series ``i``, itself included (the sparse
graph of :func:`robomem.metrics.dtw_neighbors`; the full matrix is never formed).
Series ``i`` is a *core* series when ``|N(i)| ≥ min_samples``. Clusters are the
connected components of the graph restricted to core series, numbered ``0, 1, …`` in
the order of their smallest core member's index (a border series may come before it).
A non-core series with a core neighbour is a *border* series and joins the cluster of
its **nearest** core neighbour (smallest DTW distance; on an exact tie, the smaller
cluster label); every other series is noise.
Unlike scikit-learn's DBSCAN, whose border series join whichever cluster reaches them
first, the result does not depend on the input order (up to renumbering the clusters,
and except for exact distance ties between cores of different clusters), and the same
input always gives the same labels.

**Choosing eps without labels** (:func:`suggest_eps`). The *k-distance* of a series is
its DTW distance to its ``k = min_samples − 1``-th nearest *other* series (so that a
series whose k-distance is at most ``eps`` has ``min_samples`` neighbours counting
itself, i.e. is a core series). ``method="knee"`` is the classic rule: the knee of the
sorted k-distance curve, found Kneedle-style as the point farthest below the chord of
the curve normalised to the unit square. It falls far short on data with many classes
(ArticularyWordRecognition, 25 classes: ARI 0.11 against 0.61 at the best eps), because
the knee sits where the curve turns up into the outliers, and that eps merges classes.
``method="silhouette"`` (the default) instead tries ``n_candidates`` values of eps, the
quantiles ``0, 1/(n_candidates − 1), …, 1`` of the k-distances, runs DBSCAN at each,
and keeps the eps whose labelling has the highest mean silhouette over *all* series,
noise counting 0 (so it trades cluster separation against coverage). Measured with
``min_samples=5`` on raw series (``benches/bench_cluster.py``): ArticularyWordRecognition
ARI 0.51 (best eps on a grid 0.61, knee 0.11); LIBRAS ARI 0.21 (best 0.27, knee 0.12);
with arc-length resampling 0.70 (best 0.70) and 0.21 (best 0.28). It needs all pairwise
distances, O(n²) time and memory.
"""

# X (a collection of series) and D (a distance matrix) follow scikit-learn's naming.
# ruff: noqa: N803, N806

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from numbers import Integral, Real
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from sklearn.base import BaseEstimator, ClusterMixin, _fit_context
from sklearn.cluster import HDBSCAN, OPTICS
from sklearn.metrics import silhouette_samples
from sklearn.utils._param_validation import Interval, StrOptions

from robomem.errors import UsageError
from robomem.metrics import cdist_dtw, dtw_neighbors
from robomem.preprocess import SeriesInput, as_series, inverse_variance_weights

if TYPE_CHECKING:
    from distributed import Client
    from matplotlib.axes import Axes

__all__ = [
    "TrajectoryDBSCAN",
    "TrajectoryHDBSCAN",
    "TrajectoryKMedoids",
    "TrajectoryOPTICS",
    "auto_min_cluster_size",
    "cluster_motions",
    "dbscan_graph",
    "k_distances",
    "knee_index",
    "plot_k_distance",
    "suggest_eps",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]

# The parameters every estimator here shares: how series become distances.
_METRIC_CONSTRAINTS: dict[str, list[Any]] = {
    "sakoe_chiba_radius": [Interval(Integral, 0, None, closed="left"), None],
    "weights": ["array-like", StrOptions({"inverse_variance"}), None],
    "preprocess": [callable, None],
    "n_jobs": [Integral, None],
}


# ----------------------------------------------------------------------------- helpers


def _prepare(
    X: SeriesInput,
    preprocess: Callable[[list[FloatArray]], Any] | None,
    weights: npt.ArrayLike | str | None,
    *,
    min_series: int = 1,
) -> tuple[list[FloatArray], FloatArray | None]:
    """The (preprocessed) series and the resolved dimension weights."""
    if sp.issparse(X):
        raise TypeError(
            "a sparse matrix is not a collection of series: pass arrays of shape (n, d)"
        )
    series = as_series(X, min_series=min_series)
    if preprocess is not None:
        series = as_series(preprocess(series), min_series=min_series)
    d = series[0].shape[1]
    if weights is None:
        return series, None
    if isinstance(weights, str):
        return series, inverse_variance_weights(series)
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (d,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise UsageError(
            f"weights must be {d} finite non-negative numbers (one per dimension), "
            f"got shape {w.shape}"
        )
    return series, w


def _check_graph(graph: Any, n: int | None = None) -> sp.csr_matrix:
    if not sp.issparse(graph) or graph.ndim != 2 or graph.shape[0] != graph.shape[1]:
        raise UsageError("the neighbour graph must be a square scipy sparse matrix")
    if n is not None and graph.shape[0] != n:
        raise UsageError(f"the neighbour graph has {graph.shape[0]} rows for {n} series")
    return sp.csr_matrix(graph)


def dbscan_graph(graph: Any, min_samples: int) -> tuple[npt.NDArray[np.int64], IntArray]:
    """DBSCAN labels from a symmetric ε-neighbour graph (see the module docstring).

    Parameters
    ----------
    graph : sparse matrix of shape (n_series, n_series)
        Stored entries (explicit zeros included) are the pairs within eps, their values
        the distances; the diagonal is taken as present whether stored or not. It must
        be symmetric, as :func:`robomem.metrics.dtw_neighbors` returns it.
    min_samples : int
        Neighbours (self included) that make a core series.

    Returns
    -------
    labels : ndarray of shape (n_series,) of int64
        Cluster of each series, ``-1`` for noise.
    core_sample_indices : ndarray of shape (n_core,)
        Indices of the core series, increasing.

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> D = np.array([[0, 1, 1, 9], [1, 0, 1, 9], [1, 1, 0, 2], [9, 9, 2, 0]], float)
    >>> labels, core = dbscan_graph(sp.csr_matrix(np.where(D <= 2, D, 0)), 3)
    >>> labels.tolist(), core.tolist()
    ([0, 0, 0, 0], [0, 1, 2])
    """
    g = _check_graph(graph).tocoo()
    n = g.shape[0]
    rows, cols = g.row.astype(np.intp), g.col.astype(np.intp)
    dist = np.asarray(g.data, dtype=np.float64)
    off = rows != cols
    rows, cols, dist = rows[off], cols[off], dist[off]
    degree = np.bincount(rows, minlength=n) + 1  # + the series itself
    core = degree >= min_samples
    core_idx = np.flatnonzero(core)
    labels = np.full(n, -1, dtype=np.int64)
    if core_idx.size == 0:
        return labels, core_idx
    # Components of the core-core graph, renumbered by their smallest member.
    position = np.full(n, -1, dtype=np.intp)
    position[core_idx] = np.arange(core_idx.size)
    both = core[rows] & core[cols]
    core_graph = sp.csr_matrix(
        (np.ones(int(both.sum())), (position[rows[both]], position[cols[both]])),
        shape=(core_idx.size, core_idx.size),
    )
    n_comp, comp = connected_components(core_graph, directed=False)
    smallest = np.full(n_comp, n, dtype=np.intp)
    np.minimum.at(smallest, comp, core_idx)
    rank = np.empty(n_comp, dtype=np.int64)
    rank[np.argsort(smallest, kind="stable")] = np.arange(n_comp)
    labels[core_idx] = rank[comp]
    # Border series: the nearest core neighbour, ties to the smaller label.
    border = ~core[rows] & core[cols]
    if np.any(border):
        b_rows, b_dist, b_label = rows[border], dist[border], labels[cols[border]]
        order = np.lexsort((b_label, b_dist, b_rows))
        b_rows = b_rows[order]
        first = np.concatenate([[True], b_rows[1:] != b_rows[:-1]])
        labels[b_rows[first]] = b_label[order][first]
    return labels, core_idx


def k_distances(
    X: Any,
    min_samples: int = 5,
    *,
    metric: Literal["dtw", "precomputed"] = "dtw",
    sakoe_chiba_radius: int | None = None,
    weights: npt.ArrayLike | str | None = None,
    preprocess: Callable[[list[FloatArray]], Any] | None = None,
    n_jobs: int | None = None,
) -> FloatArray:
    """Each series' DTW distance to its ``(min_samples − 1)``-th nearest other series.

    Parameters
    ----------
    X : series (see :func:`robomem.preprocess.as_series`), or with
        ``metric="precomputed"`` an array of shape (n_series, n_series) of distances.
    min_samples : int
        As for DBSCAN; ``k = min_samples − 1`` (at least 1).

    Returns
    -------
    ndarray of shape (n_series,)
        In input order (sort it for the k-distance curve).

    Examples
    --------
    >>> D = np.array([[0, 1, 4], [1, 0, 2], [4, 2, 0]], float)
    >>> k_distances(D, 2, metric="precomputed").tolist()
    [1.0, 1.0, 2.0]
    """
    D = _distance_matrix(X, metric, sakoe_chiba_radius, weights, preprocess, n_jobs)
    return _k_distances(D, min_samples)


def _distance_matrix(
    X: Any,
    metric: str,
    sakoe_chiba_radius: int | None,
    weights: npt.ArrayLike | str | None,
    preprocess: Callable[[list[FloatArray]], Any] | None,
    n_jobs: int | None,
) -> FloatArray:
    if metric == "precomputed":
        D = np.asarray(X, dtype=np.float64)
        if D.ndim != 2 or D.shape[0] != D.shape[1] or not np.all(np.isfinite(D)):
            raise UsageError("precomputed distances must be a finite (n, n) array")
        return D
    if metric != "dtw":
        raise UsageError(f"metric must be 'dtw' or 'precomputed', got {metric!r}")
    series, w = _prepare(X, preprocess, weights)
    return np.asarray(
        cdist_dtw(series, sakoe_chiba_radius=sakoe_chiba_radius, weights=w, n_jobs=n_jobs),
        dtype=np.float64,
    )


def _k_distances(D: FloatArray, min_samples: int) -> FloatArray:
    n = D.shape[0]
    k = max(1, int(min_samples) - 1)
    if n < 2:
        return np.zeros(n)
    k = min(k, n - 1)
    others = D.copy()
    np.fill_diagonal(others, np.inf)  # "other" series only, even if a duplicate is at 0
    return np.asarray(np.partition(others, k - 1, axis=1)[:, k - 1], dtype=np.float64)


def knee_index(values: npt.ArrayLike) -> int:
    """Index of the knee of an increasing curve, Kneedle-style.

    The curve ``(i, values[i])`` (``values`` sorted increasingly) is scaled to the unit
    square; the knee is the point farthest below the chord from the first point to the
    last, i.e. the index maximising ``x_i − y_i``.

    Examples
    --------
    >>> knee_index([1.0, 1.1, 1.2, 1.3, 5.0, 9.0])
    3
    """
    y = np.sort(np.asarray(values, dtype=np.float64))
    if y.size < 3 or y[-1] == y[0]:
        return int(y.size // 2)
    x = np.linspace(0.0, 1.0, y.size)
    yn = (y - y[0]) / (y[-1] - y[0])
    return int(np.argmax(x - yn))


def _coverage_silhouette(D: FloatArray, labels: npt.NDArray[np.int64]) -> float:
    clustered = labels >= 0
    if np.unique(labels[clustered]).size < 2:
        return -1.0
    inner = D[np.ix_(clustered, clustered)]
    scores = silhouette_samples(inner, labels[clustered], metric="precomputed")
    return float(np.sum(scores) / labels.size)


def _graph_from_matrix(D: FloatArray, eps: float) -> sp.csr_matrix:
    within = eps >= D
    np.fill_diagonal(within, True)
    rows, cols = np.nonzero(within)
    values = D[rows, cols]
    values[rows == cols] = 0.0
    return sp.csr_matrix((values, (rows, cols)), shape=D.shape)


def _suggest_from_matrix(D: FloatArray, min_samples: int, method: str, n_candidates: int) -> float:
    kd = _k_distances(D, min_samples)
    if method == "knee":
        return float(np.sort(kd)[knee_index(kd)])
    if method != "silhouette":
        raise UsageError(f"method must be 'silhouette' or 'knee', got {method!r}")
    candidates = np.unique(np.quantile(kd, np.linspace(0.0, 1.0, max(2, n_candidates))))
    best_eps, best_score = float(candidates[-1]), -np.inf
    for eps in candidates:
        labels, _ = dbscan_graph(_graph_from_matrix(D, float(eps)), min_samples)
        score = _coverage_silhouette(D, labels)
        if score > best_score:  # strict: ties keep the smaller eps
            best_eps, best_score = float(eps), score
    return best_eps


def suggest_eps(
    X: Any,
    min_samples: int = 5,
    *,
    method: Literal["silhouette", "knee"] = "silhouette",
    metric: Literal["dtw", "precomputed"] = "dtw",
    n_candidates: int = 50,
    sakoe_chiba_radius: int | None = None,
    weights: npt.ArrayLike | str | None = None,
    preprocess: Callable[[list[FloatArray]], Any] | None = None,
    n_jobs: int | None = None,
) -> float:
    """An eps for :class:`TrajectoryDBSCAN`, chosen without labels.

    See the module docstring for the two methods and how they were measured:
    ``"silhouette"`` (default) tries the ``n_candidates`` quantiles of the k-distances
    and keeps the one with the best silhouette (noise scoring 0); ``"knee"`` is the
    knee of the sorted k-distance curve (``k = min_samples − 1``, neighbours other than
    the series itself).

    Parameters
    ----------
    X : series, or with ``metric="precomputed"`` an (n, n) array of DTW distances.
    min_samples : int
        The ``min_samples`` DBSCAN will use.

    Returns
    -------
    float

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> X = [c + 0.05 * rng.standard_normal((20, 1)) for c in (0.0, 3.0) for _ in range(10)]
    >>> eps = suggest_eps(X, min_samples=5)
    >>> TrajectoryDBSCAN(eps=eps, min_samples=5).fit(X).n_clusters_
    2
    """
    if isinstance(min_samples, bool) or not isinstance(min_samples, Integral) or min_samples < 1:
        raise UsageError(f"min_samples must be a positive integer, got {min_samples!r}")
    D = _distance_matrix(X, metric, sakoe_chiba_radius, weights, preprocess, n_jobs)
    return _suggest_from_matrix(D, int(min_samples), method, n_candidates)


def plot_k_distance(
    X: Any,
    min_samples: int = 5,
    eps: float | None = None,
    ax: Axes | None = None,
    *,
    metric: Literal["dtw", "precomputed"] = "dtw",
    sakoe_chiba_radius: int | None = None,
    weights: npt.ArrayLike | str | None = None,
    preprocess: Callable[[list[FloatArray]], Any] | None = None,
    n_jobs: int | None = None,
) -> Axes:
    """Plot the sorted k-distance curve with the chosen eps and the knee marked.

    ``X`` is series or (``metric="precomputed"``) a distance matrix; ``eps`` defaults to
    :func:`suggest_eps`. Returns the Axes (a new figure's when ``ax`` is None).

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> D = np.abs(np.subtract.outer(np.arange(8.0), np.arange(8.0)))
    >>> ax = plot_k_distance(D, 3, eps=2.0, metric="precomputed")
    >>> ax.get_ylabel()
    'DTW distance to the 2nd nearest other series'
    """
    import matplotlib.pyplot as plt

    D = _distance_matrix(X, metric, sakoe_chiba_radius, weights, preprocess, n_jobs)
    kd = np.sort(_k_distances(D, min_samples))
    if eps is None:
        eps = _suggest_from_matrix(D, min_samples, "silhouette", 50)
    if ax is None:
        _, ax = plt.subplots()
    k = max(1, min_samples - 1)
    ax.plot(np.arange(kd.size), kd, label=f"{k}-distance (sorted)")
    knee = knee_index(kd)
    ax.plot([knee], [kd[knee]], "o", label=f"knee: {kd[knee]:.4g}")
    ax.axhline(eps, color="C3", linestyle="--", label=f"eps = {eps:.4g}")
    suffix = {1: "st", 2: "nd", 3: "rd"}.get(k if k < 20 else k % 10, "th")
    ax.set_xlabel("series, sorted by k-distance")
    ax.set_ylabel(f"DTW distance to the {k}{suffix} nearest other series")
    ax.legend()
    return ax


# -------------------------------------------------------------------------- estimators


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
        from robomem import distributed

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


class _TrajectoryClusterer(ClusterMixin, BaseEstimator):  # type: ignore[misc]
    """What every estimator here shares: series in, DTW distances out."""

    sakoe_chiba_radius: int | None
    weights: npt.ArrayLike | str | None
    preprocess: Callable[[list[FloatArray]], Any] | None
    n_jobs: int | None

    def _series(self, X: Any, min_series: int = 1) -> tuple[list[FloatArray], FloatArray | None]:
        series, w = _prepare(X, self.preprocess, self.weights, min_series=min_series)
        self.n_series_ = len(series)
        self.weights_ = w
        return series, w

    def _full_matrix(self, X: Any, min_series: int = 1) -> FloatArray:
        series, w = self._series(X, min_series)
        return np.asarray(
            cdist_dtw(
                series, sakoe_chiba_radius=self.sakoe_chiba_radius, weights=w, n_jobs=self.n_jobs
            ),
            dtype=np.float64,
        )

    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.input_tags.two_d_array = True  # read as univariate series
        tags.input_tags.allow_nan = False
        tags.non_deterministic = False
        return tags


class TrajectoryDBSCAN(_TrajectoryClusterer):
    """DBSCAN of series on their DTW ε-graph, with a deterministic border rule.

    The ε-graph comes from :func:`robomem.metrics.dtw_neighbors` (sparse: the full
    distance matrix is never formed when ``eps`` is given), and clustering is
    :func:`dbscan_graph`: core series have at least ``min_samples`` neighbours within
    ``eps`` (self included), clusters are connected components of core series numbered
    by their smallest member index, and a border series joins the cluster of its
    nearest core neighbour (smallest DTW distance; ties go to the smaller label).

    Parameters
    ----------
    eps : float or "auto"
        The neighbourhood radius, in DTW units. ``"auto"`` chooses it with
        :func:`suggest_eps` (``method="silhouette"``), which computes all pairwise
        distances.
    min_samples : int
        Neighbours (self included) that make a core series.
    sakoe_chiba_radius : int or None
        DTW band radius, passed to the metric.
    weights : array-like of shape (d,), "inverse_variance" or None
        DTW dimension weights, passed to the metric; ``"inverse_variance"`` computes
        them from the data with :func:`robomem.preprocess.inverse_variance_weights`.
    preprocess : callable or None
        Applied to the list of series before the distances, e.g.
        :class:`robomem.preprocess.Preprocess`.
    n_jobs : int or None
        Threads for the metric.

    Attributes
    ----------
    labels_ : ndarray of shape (n_series,)
        Cluster of each series; ``-1`` is noise.
    core_sample_indices_ : ndarray of shape (n_core,)
        Indices of the core series.
    n_clusters_ : int
        Number of clusters.
    eps_ : float
        The eps used (``eps`` itself, or the suggested one).
    n_edges_ : int
        Pairs of distinct series within ``eps_`` (edges of the ε-graph).
    mean_degree_ : float
        Mean number of neighbours per series, self excluded.
    weights_ : ndarray of shape (d,) or None
        The dimension weights used.
    pruning_stats_ : robomem.metrics.PruningStats or None
        How the ε-graph's lower bounds pruned pairs (None with ``eps="auto"``, which
        computes every distance).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> line = np.linspace(0.0, 1.0, 30)[:, None]
    >>> X = [line + 0.02 * rng.standard_normal((30, 1)) for _ in range(6)]
    >>> X += [np.sin(6 * line) + 0.02 * rng.standard_normal((30, 1)) for _ in range(6)]
    >>> X.append(5.0 + line)  # far from everything
    >>> model = TrajectoryDBSCAN(eps=1.0, min_samples=3).fit(X)
    >>> model.labels_.tolist()
    [0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, -1]
    >>> model.n_clusters_
    2
    """

    _parameter_constraints: dict[str, list[Any]] = {  # noqa: RUF012 (sklearn's API)
        "eps": [Interval(Real, 0.0, None, closed="neither"), StrOptions({"auto"})],
        "min_samples": [Interval(Integral, 1, None, closed="left")],
        **_METRIC_CONSTRAINTS,
    }

    def __init__(
        self,
        *,
        eps: float | str = "auto",
        min_samples: int = 5,
        sakoe_chiba_radius: int | None = None,
        weights: npt.ArrayLike | str | None = None,
        preprocess: Callable[[list[FloatArray]], Any] | None = None,
        n_jobs: int | None = None,
    ) -> None:
        self.eps = eps
        self.min_samples = min_samples
        self.sakoe_chiba_radius = sakoe_chiba_radius
        self.weights = weights
        self.preprocess = preprocess
        self.n_jobs = n_jobs

    @_fit_context(prefer_skip_nested_validation=True)  # type: ignore[untyped-decorator]
    def fit(self, X: Any, y: Any = None) -> TrajectoryDBSCAN:
        """Cluster the series ``X``; ``y`` is ignored. Returns self."""
        series, w = self._series(X)
        if isinstance(self.eps, str):
            D = np.asarray(
                cdist_dtw(
                    series,
                    sakoe_chiba_radius=self.sakoe_chiba_radius,
                    weights=w,
                    n_jobs=self.n_jobs,
                ),
                dtype=np.float64,
            )
            self.eps_ = _suggest_from_matrix(D, self.min_samples, "silhouette", 50)
            graph = _graph_from_matrix(D, self.eps_)
            self.pruning_stats_ = None
        else:
            self.eps_ = float(self.eps)
            graph, stats = dtw_neighbors(
                series,
                self.eps_,
                sakoe_chiba_radius=self.sakoe_chiba_radius,
                weights=w,
                n_jobs=self.n_jobs,
                return_stats=True,
            )
            self.pruning_stats_ = stats
        graph = _check_graph(graph, len(series))
        labels, core = dbscan_graph(graph, self.min_samples)
        self.labels_ = labels
        self.core_sample_indices_ = core
        self.n_clusters_ = int(labels.max()) + 1 if labels.size else 0
        coo = graph.tocoo()
        off_diagonal = int(np.count_nonzero(coo.row != coo.col))
        self.n_edges_ = off_diagonal // 2
        self.mean_degree_ = off_diagonal / len(series)
        return self


def _pad_graph(graph: sp.csr_matrix, k: int, far: float) -> sp.csr_matrix:
    """Give every row at least ``k`` stored entries, the added ones at distance ``far``.

    scikit-learn's OPTICS asks a precomputed sparse graph for each series' ``k`` nearest
    neighbours and refuses rows with fewer. A series with fewer than ``k`` neighbours
    within ``max_eps`` has no core distance (OPTICS sets core distances above
    ``max_eps`` to infinity) and is never reached through the padding (reachability only
    looks within ``max_eps``), so padding with any ``far > max_eps`` changes nothing.
    """
    g = sp.csr_matrix(graph, copy=True)
    n = g.shape[0]
    need = np.maximum(0, min(k, n) - np.diff(g.indptr))
    if not np.any(need):
        return g
    rows: list[int] = []
    cols: list[int] = []
    for i in np.flatnonzero(need):
        present = set(g.indices[g.indptr[i] : g.indptr[i + 1]].tolist())
        free = (j for j in range(n) if j not in present)
        for _ in range(int(need[i])):
            rows.append(int(i))
            cols.append(next(free))
    # Built from coordinates, not by adding matrices, which would drop the explicit
    # zeros (the diagonal, identical series) that count as neighbours.
    coo = g.tocoo()
    return sp.csr_matrix(
        (
            np.concatenate([coo.data, np.full(len(rows), far)]),
            (np.concatenate([coo.row, rows]), np.concatenate([coo.col, cols])),
        ),
        shape=g.shape,
    )


class TrajectoryOPTICS(_TrajectoryClusterer):
    """scikit-learn's :class:`~sklearn.cluster.OPTICS` on DTW distances.

    With a finite ``max_eps`` it is given the sparse ε-graph
    (:func:`robomem.metrics.dtw_neighbors` at ``max_eps``); otherwise the full matrix
    (:func:`robomem.metrics.cdist_dtw`). Parameters other than the metric ones are
    OPTICS's own.

    Attributes
    ----------
    labels_, reachability_, ordering_, core_distances_, predecessor_, cluster_hierarchy_
        As for :class:`~sklearn.cluster.OPTICS`; noise is ``-1``.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> X = [c + 0.05 * rng.standard_normal((15, 2)) for c in (0.0, 2.0) for _ in range(8)]
    >>> model = TrajectoryOPTICS(min_samples=4).fit(X)
    >>> model.labels_[:8].tolist() == [0] * 8, model.labels_[8:].tolist() == [1] * 8
    (True, True)
    """

    _parameter_constraints: dict[str, list[Any]] = {  # noqa: RUF012
        "min_samples": [Interval(Integral, 2, None, closed="left")],
        "max_eps": [Interval(Real, 0, None, closed="right")],
        "cluster_method": [StrOptions({"xi", "dbscan"})],
        "eps": [Interval(Real, 0, None, closed="neither"), None],
        "xi": [Interval(Real, 0, 1, closed="both")],
        "min_cluster_size": [Interval(Integral, 2, None, closed="left"), None],
        **_METRIC_CONSTRAINTS,
    }

    def __init__(
        self,
        *,
        min_samples: int = 5,
        max_eps: float = np.inf,
        cluster_method: str = "xi",
        eps: float | None = None,
        xi: float = 0.05,
        min_cluster_size: int | None = None,
        sakoe_chiba_radius: int | None = None,
        weights: npt.ArrayLike | str | None = None,
        preprocess: Callable[[list[FloatArray]], Any] | None = None,
        n_jobs: int | None = None,
    ) -> None:
        self.min_samples = min_samples
        self.max_eps = max_eps
        self.cluster_method = cluster_method
        self.eps = eps
        self.xi = xi
        self.min_cluster_size = min_cluster_size
        self.sakoe_chiba_radius = sakoe_chiba_radius
        self.weights = weights
        self.preprocess = preprocess
        self.n_jobs = n_jobs

    @_fit_context(prefer_skip_nested_validation=True)  # type: ignore[untyped-decorator]
    def fit(self, X: Any, y: Any = None) -> TrajectoryOPTICS:
        """Cluster the series ``X``; ``y`` is ignored. Returns self."""
        series, w = self._series(X, min_series=2)
        if len(series) < self.min_samples:
            raise UsageError(
                f"OPTICS needs at least min_samples={self.min_samples} series, got {len(series)}"
            )
        distances: Any
        if np.isfinite(self.max_eps):
            graph = dtw_neighbors(
                series,
                float(self.max_eps),
                sakoe_chiba_radius=self.sakoe_chiba_radius,
                weights=w,
                n_jobs=self.n_jobs,
            )
            distances = _pad_graph(graph, self.min_samples, 2.0 * float(self.max_eps) + 1.0)
        else:
            distances = cdist_dtw(
                series, sakoe_chiba_radius=self.sakoe_chiba_radius, weights=w, n_jobs=self.n_jobs
            )
        optics = OPTICS(
            min_samples=self.min_samples,
            max_eps=self.max_eps,
            metric="precomputed",
            cluster_method=self.cluster_method,
            eps=self.eps,
            xi=self.xi,
            min_cluster_size=self.min_cluster_size,
        ).fit(distances)
        self.labels_ = optics.labels_
        self.reachability_ = optics.reachability_
        self.ordering_ = optics.ordering_
        self.core_distances_ = optics.core_distances_
        self.predecessor_ = optics.predecessor_
        if self.cluster_method == "xi":
            self.cluster_hierarchy_ = optics.cluster_hierarchy_
        return self


class TrajectoryHDBSCAN(_TrajectoryClusterer):
    """scikit-learn's :class:`~sklearn.cluster.HDBSCAN` on the full DTW matrix.

    Parameters other than the metric ones are HDBSCAN's own.

    Attributes
    ----------
    labels_ : ndarray of shape (n_series,)
        ``-1`` is noise.
    probabilities_ : ndarray of shape (n_series,)
        Strength of each series' membership of its cluster.

    Examples
    --------
    >>> rng = np.random.default_rng(2)
    >>> X = [c + 0.05 * rng.standard_normal((15, 2)) for c in (0.0, 2.0) for _ in range(8)]
    >>> labels = TrajectoryHDBSCAN(min_cluster_size=4).fit(X).labels_
    >>> len(set(labels[:8])), len(set(labels[8:])), labels[0] != labels[8]
    (1, 1, np.True_)
    """

    _parameter_constraints: dict[str, list[Any]] = {  # noqa: RUF012
        "min_cluster_size": [Interval(Integral, 2, None, closed="left")],
        "min_samples": [Interval(Integral, 1, None, closed="left"), None],
        "cluster_selection_epsilon": [Interval(Real, 0, None, closed="left")],
        "max_cluster_size": [Interval(Integral, 0, None, closed="left"), None],
        "alpha": [Interval(Real, 0, None, closed="neither")],
        "cluster_selection_method": [StrOptions({"eom", "leaf"})],
        "allow_single_cluster": ["boolean"],
        **_METRIC_CONSTRAINTS,
    }

    def __init__(
        self,
        *,
        min_cluster_size: int = 5,
        min_samples: int | None = None,
        cluster_selection_epsilon: float = 0.0,
        max_cluster_size: int | None = None,
        alpha: float = 1.0,
        cluster_selection_method: str = "eom",
        allow_single_cluster: bool = False,
        sakoe_chiba_radius: int | None = None,
        weights: npt.ArrayLike | str | None = None,
        preprocess: Callable[[list[FloatArray]], Any] | None = None,
        n_jobs: int | None = None,
    ) -> None:
        self.min_cluster_size = min_cluster_size
        self.min_samples = min_samples
        self.cluster_selection_epsilon = cluster_selection_epsilon
        self.max_cluster_size = max_cluster_size
        self.alpha = alpha
        self.cluster_selection_method = cluster_selection_method
        self.allow_single_cluster = allow_single_cluster
        self.sakoe_chiba_radius = sakoe_chiba_radius
        self.weights = weights
        self.preprocess = preprocess
        self.n_jobs = n_jobs

    @_fit_context(prefer_skip_nested_validation=True)  # type: ignore[untyped-decorator]
    def fit(self, X: Any, y: Any = None) -> TrajectoryHDBSCAN:
        """Cluster the series ``X``; ``y`` is ignored. Returns self."""
        D = self._full_matrix(X, min_series=2)
        hdbscan = HDBSCAN(
            min_cluster_size=min(self.min_cluster_size, D.shape[0]),
            min_samples=self.min_samples,
            cluster_selection_epsilon=self.cluster_selection_epsilon,
            max_cluster_size=self.max_cluster_size,
            metric="precomputed",
            alpha=self.alpha,
            cluster_selection_method=self.cluster_selection_method,
            allow_single_cluster=self.allow_single_cluster,
            copy=True,
        ).fit(D)
        self.labels_ = hdbscan.labels_
        self.probabilities_ = hdbscan.probabilities_
        return self


class TrajectoryKMedoids(_TrajectoryClusterer):
    """k-medoids of series on the full DTW matrix, with the ``kmedoids`` package.

    Parameters
    ----------
    n_clusters : int
        Number of medoids.
    method : {"fasterpam", "fastpam1", "pam", "alternate"}
        The ``kmedoids`` algorithm; FasterPAM by default.
    init : {"random", "first", "build"}
        Initial medoids (``"build"`` is PAM's deterministic BUILD).
    max_iter : int
        Iteration cap.
    random_state : int, RandomState or None
        Seed for ``init="random"``.

    Attributes
    ----------
    labels_ : ndarray of shape (n_series,)
        Index of the medoid each series is nearest to (no noise).
    medoid_indices_ : ndarray of shape (n_clusters,)
        Indices of the medoid series.
    inertia_ : float
        Sum of the DTW distances of the series to their medoids.
    n_iter_ : int
        Iterations run.

    Examples
    --------
    >>> rng = np.random.default_rng(3)
    >>> X = [c + 0.05 * rng.standard_normal((15, 2)) for c in (0.0, 2.0) for _ in range(5)]
    >>> model = TrajectoryKMedoids(n_clusters=2, random_state=0).fit(X)
    >>> len(set(model.labels_[:5])), len(set(model.labels_[5:])), model.medoid_indices_.size
    (1, 1, 2)
    """

    _parameter_constraints: dict[str, list[Any]] = {  # noqa: RUF012
        "n_clusters": [Interval(Integral, 1, None, closed="left")],
        "method": [StrOptions({"fasterpam", "fastpam1", "pam", "alternate"})],
        "init": [StrOptions({"random", "first", "build"})],
        "max_iter": [Interval(Integral, 1, None, closed="left")],
        "random_state": ["random_state"],
        **_METRIC_CONSTRAINTS,
    }

    def __init__(
        self,
        *,
        n_clusters: int = 8,
        method: str = "fasterpam",
        init: str = "random",
        max_iter: int = 300,
        random_state: Any = None,
        sakoe_chiba_radius: int | None = None,
        weights: npt.ArrayLike | str | None = None,
        preprocess: Callable[[list[FloatArray]], Any] | None = None,
        n_jobs: int | None = None,
    ) -> None:
        self.n_clusters = n_clusters
        self.method = method
        self.init = init
        self.max_iter = max_iter
        self.random_state = random_state
        self.sakoe_chiba_radius = sakoe_chiba_radius
        self.weights = weights
        self.preprocess = preprocess
        self.n_jobs = n_jobs

    @_fit_context(prefer_skip_nested_validation=True)  # type: ignore[untyped-decorator]
    def fit(self, X: Any, y: Any = None) -> TrajectoryKMedoids:
        """Cluster the series ``X``; ``y`` is ignored. Returns self."""
        import kmedoids
        from sklearn.utils import check_random_state

        D = self._full_matrix(X)
        if self.n_clusters > D.shape[0]:
            raise UsageError(f"n_clusters={self.n_clusters} is more than the {D.shape[0]} series")
        seed = int(check_random_state(self.random_state).randint(np.iinfo(np.int32).max))
        algorithm = getattr(kmedoids, self.method)
        result = algorithm(
            D, self.n_clusters, max_iter=self.max_iter, init=self.init, random_state=seed
        )
        self.medoid_indices_ = np.asarray(result.medoids, dtype=np.intp)
        self.labels_ = np.asarray(result.labels, dtype=np.int64)
        self.inertia_ = float(result.loss)
        self.n_iter_ = max(1, int(result.n_iter))
        return self
