"""Clustering trajectories by shape, on DTW distances: scikit-learn estimators.

The estimators take a collection of series (a sequence of arrays of shape
``(n_points_i, d)`` of any lengths, or :class:`~robomem.model.Trajectory` objects, or a
3-D array; a 2-D array of shape ``(n_samples, n_features)`` is ``n_samples`` univariate
series, see :func:`robomem.shapes.preprocess.as_series`), optionally preprocess them
(``preprocess=``, e.g. :class:`robomem.shapes.preprocess.Preprocess`), and cluster them by
their DTW distances from :mod:`robomem.shapes.metrics` (band ``sakoe_chiba_radius``, dimension
``weights``). Noise is label ``-1``.

:class:`TrajectoryDBSCAN` is DBSCAN on the ε-graph (:mod:`robomem.shapes.dbscan`, whose
docstring defines it), its eps given or chosen without labels (:mod:`robomem.shapes.eps`);
:class:`TrajectoryOPTICS` and :class:`TrajectoryHDBSCAN` are scikit-learn's, and
:class:`TrajectoryKMedoids` the ``kmedoids`` package's, on DTW distances.
"""

# X (a collection of series) and D (a distance matrix) follow scikit-learn's naming.
# ruff: noqa: N803, N806

from __future__ import annotations

from collections.abc import Callable
from numbers import Integral, Real
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from sklearn.base import BaseEstimator, ClusterMixin, _fit_context
from sklearn.cluster import HDBSCAN, OPTICS
from sklearn.utils._param_validation import Interval, StrOptions

from robomem.errors import UsageError
from robomem.shapes.dbscan import _check_graph, _graph_from_matrix, dbscan_graph
from robomem.shapes.distances import _prepare
from robomem.shapes.eps import _suggest_from_matrix
from robomem.shapes.metrics import cdist_dtw, dtw_neighbors

__all__ = [
    "TrajectoryDBSCAN",
    "TrajectoryHDBSCAN",
    "TrajectoryKMedoids",
    "TrajectoryOPTICS",
]

FloatArray = npt.NDArray[np.float64]

# The parameters every estimator here shares: how series become distances.
_METRIC_CONSTRAINTS: dict[str, list[Any]] = {
    "sakoe_chiba_radius": [Interval(Integral, 0, None, closed="left"), None],
    "weights": ["array-like", StrOptions({"inverse_variance"}), None],
    "preprocess": [callable, None],
    "n_jobs": [Integral, None],
}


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

    The ε-graph comes from :func:`robomem.shapes.metrics.dtw_neighbors` (sparse: the full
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
        them from the data with :func:`robomem.shapes.preprocess.inverse_variance_weights`.
    preprocess : callable or None
        Applied to the list of series before the distances, e.g.
        :class:`robomem.shapes.preprocess.Preprocess`.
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
    pruning_stats_ : robomem.shapes.metrics.PruningStats or None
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
    (:func:`robomem.shapes.metrics.dtw_neighbors` at ``max_eps``); otherwise the full matrix
    (:func:`robomem.shapes.metrics.cdist_dtw`). Parameters other than the metric ones are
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
