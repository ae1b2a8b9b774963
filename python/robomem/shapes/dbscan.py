"""DBSCAN of series on their DTW ε-graph, with a deterministic border rule.

:func:`dbscan_graph`; the estimator is :class:`~robomem.shapes.estimators.TrajectoryDBSCAN`.
Let ``N(i)`` be the series within DTW distance ``eps`` of series ``i``, itself included
(the sparse graph of :func:`robomem.shapes.metrics.dtw_neighbors`; the full matrix is
never formed).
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

:func:`_graph_from_matrix` cuts the graph at ``eps`` from a full distance matrix instead.
"""

# X (a collection of series) and D (a distance matrix) follow scikit-learn's naming.
# ruff: noqa: N803

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from robomem.errors import UsageError

__all__ = ["dbscan_graph"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]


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
        be symmetric, as :func:`robomem.shapes.metrics.dtw_neighbors` returns it.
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


def _graph_from_matrix(D: FloatArray, eps: float) -> sp.csr_matrix:
    within = eps >= D
    np.fill_diagonal(within, True)
    rows, cols = np.nonzero(within)
    values = D[rows, cols]
    values[rows == cols] = 0.0
    return sp.csr_matrix((values, (rows, cols)), shape=D.shape)
