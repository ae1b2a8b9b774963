"""The ε-graph of many series on a Dask distributed cluster: exact, in blocks of rows.

One machine computes the ε-graph of :func:`robomem.shapes.metrics.dtw_neighbors` on its own
cores; when the series are too many for it, :func:`dtw_neighbors` here computes the
same graph on the workers of a ``distributed.Client``::

    from distributed import Client
    from robomem.distributed import dtw_neighbors

    with Client("tcp://scheduler:8786") as client:      # or Client(LocalCluster(...))
        graph = dtw_neighbors(series, 0.2, client=client)

How: the series are sent to every worker once (``client.scatter(..., broadcast=True)``);
the graph's rows are cut into blocks of about equal numbers of pairs (row ``i`` holds
the ``n − 1 − i`` pairs ``(i, j > i)``), and each block is one task that runs the
core's cascade (bounds, then early-abandoning DTW) on its rows
(``robomem_core::neighbors::eps_rows``). A row's neighbours do not depend on which
rows are computed with it, so the gathered rows make the same graph as the local run,
bit for bit: the same edges, the same distances, the same pruning counts. A task whose
worker dies is run again elsewhere by the scheduler; it computes the same rows, and the
graph is put together once every block is in.

The ``dask`` extra installs Dask (``pip install 'robomem[dask]'``); this module does not
import it (the client is given). :mod:`robomem.distributed` gives these functions with
its client's :func:`~robomem.distributed.connect` and :func:`~robomem.distributed.on_worker`.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix, csr_matrix

from robomem import _core
from robomem.errors import UsageError
from robomem.shapes.metrics import (
    DatasetLike,
    PruningStats,
    _dataset,
    _eps,
    _graph_options,
    _radius,
    _threads,
    _weights,
)

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["cdist_dtw", "dtw_neighbors", "row_blocks"]

BLOCKS_PER_THREAD = 4
"""Blocks a worker thread gets by default: enough that a slow or lost worker's share
is spread over the others, few enough that scheduling stays a small part of the run."""


def row_blocks(n: int, blocks: int) -> list[tuple[int, int]]:
    """At most ``blocks`` ranges of rows ``[lo, hi)`` covering ``0 … n − 1``, each
    holding about the same number of pairs ``(i, j > i)``.

    >>> row_blocks(5, 2)  # rows hold 4, 3, 2, 1, 0 pairs: a block from the row whose
    ...                   # pairs before it reach half of the 10
    [(0, 2), (2, 5)]
    """
    if n < 0 or blocks < 1:
        raise UsageError(f"row_blocks needs n >= 0 and blocks >= 1, not {n} and {blocks}")
    if n == 0:
        return []
    pairs = np.arange(n - 1, -1, -1, dtype=np.float64)  # row i: n − 1 − i pairs
    before = np.concatenate([[0.0], np.cumsum(pairs)])  # pairs before row i
    total = before[-1]
    if total == 0:
        return [(0, n)]
    cuts = np.searchsorted(before, np.linspace(0.0, total, blocks + 1)[1:-1], side="left")
    edges = sorted({0, n, *(int(c) for c in cuts if 0 < c < n)})
    return list(itertools.pairwise(edges))


_aligned: tuple[Any, Any] = (None, None)  # on a worker: the series last given, aligned


def _aligned_series(xs: list[npt.NDArray[np.float64]]) -> list[npt.NDArray[np.float64]]:
    """The series as the core reads them (run on a worker)."""
    # Dask's deserialiser may place small arrays at unaligned offsets of one frame; the
    # core reads aligned float64. Aligned once a worker (its tasks get the same list);
    # the pair is read and replaced whole, so tasks of other graphs on other threads
    # never see another's series.
    global _aligned
    given, aligned = _aligned
    if given is not xs:
        aligned = [np.require(x, np.float64, ["C", "A"]) for x in xs]
        _aligned = (xs, aligned)
    return list(aligned)


def _neighbor_rows(
    xs: list[npt.NDArray[np.float64]], lo: int, hi: int, eps: float, options: dict[str, Any]
) -> tuple[Any, Any, Any, dict[str, int]]:
    """One block of the ε-graph: rows ``lo … hi − 1`` (run on a worker)."""
    return _core.dtw_neighbor_rows(_aligned_series(xs), eps, lo, hi, **options)


def _matrix_rows(
    xs: list[npt.NDArray[np.float64]], lo: int, hi: int, options: dict[str, Any]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64] | None]:
    """One block of the DTW matrix (run on a worker): its rows ``lo … hi − 1`` against
    themselves (symmetric, as the local run computes them) and against the rows after."""
    series = _aligned_series(xs)
    block = series[lo:hi]
    square = np.asarray(_core.cdist_dtw(block, None, **options))
    rest = series[hi:]
    after = np.asarray(_core.cdist_dtw(block, rest, **options)) if rest else None
    return square, after


def cdist_dtw(
    X: DatasetLike,  # noqa: N803
    *,
    client: Client,
    sakoe_chiba_radius: int | None = None,
    weights: npt.ArrayLike | None = None,
    squared: bool = False,
    blocks: int | None = None,
    threads_per_task: int = 1,
    on_block: Callable[[int, int], None] | None = None,
) -> npt.NDArray[np.float64]:
    """:func:`robomem.shapes.metrics.cdist_dtw` of ``X`` against itself on the workers of
    ``client``, in blocks of rows of about equal pair counts (:func:`row_blocks`).

    Each task computes its rows against themselves and against every later row, with
    the core's lane kernels as the local run does; each distance is the scalar kernel's
    bit for bit whatever pairs share its lanes, so the matrix is the local one exactly.

    Parameters
    ----------
    X, sakoe_chiba_radius, weights, squared
        As in :func:`robomem.shapes.metrics.cdist_dtw`.
    client, blocks, threads_per_task, on_block
        As in :func:`dtw_neighbors`.

    Returns
    -------
    ndarray of shape (n, n)
        Symmetric, with a zero diagonal.
    """
    xs = _dataset(X, "X")
    cluster: Any = client  # distributed's API is untyped
    options = {
        "band": _radius(sakoe_chiba_radius),
        "weights": _weights(weights, xs[0].shape[1]),
        "squared": bool(squared),
        "threads": _threads(threads_per_task),
    }
    n = len(xs)
    ranges = row_blocks(n, min(_blocks(cluster, blocks), n))
    out = np.zeros((n, n))
    for (lo, hi), (square, after) in zip(
        ranges, _run_blocks(cluster, xs, _matrix_rows, ranges, (options,), on_block), strict=True
    ):
        out[lo:hi, lo:hi] = square
        if after is not None:
            out[lo:hi, hi:] = after
            out[hi:, lo:hi] = after.T
    return out


def _blocks(cluster: Any, blocks: int | None) -> int:
    if blocks is None:
        threads = sum(cluster.nthreads().values()) or 1
        blocks = BLOCKS_PER_THREAD * threads
    if isinstance(blocks, bool) or not isinstance(blocks, int) or blocks < 1:
        raise UsageError(f"blocks must be an integer >= 1, not {blocks!r}")
    return blocks


def _run_blocks(
    cluster: Any,
    xs: list[npt.NDArray[np.float64]],
    task: Callable[..., Any],
    ranges: list[tuple[int, int]],
    args: tuple[Any, ...],
    on_block: Callable[[int, int], None] | None,
) -> list[Any]:
    """``task(series, lo, hi, *args)`` for each range, on the workers (the series
    scattered to each once); the results in the order of ``ranges``."""
    from distributed import as_completed

    [shared] = cluster.scatter([xs], broadcast=True, hash=False)
    futures = [cluster.submit(task, shared, lo, hi, *args, pure=False) for lo, hi in ranges]
    parts: dict[Any, Any] = {}
    try:
        for done, future in enumerate(as_completed(futures), 1):  # type: ignore[no-untyped-call]
            parts[future.key] = future.result()
            if on_block is not None:
                on_block(done, len(futures))
    finally:  # the series and any block still running released, also on an error
        cluster.cancel([*futures, shared])
    return [parts[f.key] for f in futures]


@overload
def dtw_neighbors(
    X: DatasetLike,  # noqa: N803
    eps: float,
    *,
    client: Client,
    sakoe_chiba_radius: int | None = ...,
    weights: npt.ArrayLike | None = ...,
    squared: bool = ...,
    symmetric_bound: bool = ...,
    blocks: int | None = ...,
    threads_per_task: int = ...,
    on_block: Callable[[int, int], None] | None = ...,
    return_stats: Literal[False] = ...,
) -> csr_matrix: ...
@overload
def dtw_neighbors(
    X: DatasetLike,  # noqa: N803
    eps: float,
    *,
    client: Client,
    sakoe_chiba_radius: int | None = ...,
    weights: npt.ArrayLike | None = ...,
    squared: bool = ...,
    symmetric_bound: bool = ...,
    blocks: int | None = ...,
    threads_per_task: int = ...,
    on_block: Callable[[int, int], None] | None = ...,
    return_stats: Literal[True],
) -> tuple[csr_matrix, PruningStats]: ...
def dtw_neighbors(
    X: DatasetLike,  # noqa: N803
    eps: float,
    *,
    client: Client,
    sakoe_chiba_radius: int | None = None,
    weights: npt.ArrayLike | None = None,
    squared: bool = False,
    symmetric_bound: bool = True,
    blocks: int | None = None,
    threads_per_task: int = 1,
    on_block: Callable[[int, int], None] | None = None,
    return_stats: bool = False,
) -> csr_matrix | tuple[csr_matrix, PruningStats]:
    """:func:`robomem.shapes.metrics.dtw_neighbors` on the workers of ``client``: the same
    graph (and pruning counts), computed in blocks of rows (module docstring).

    Parameters
    ----------
    X, eps, sakoe_chiba_radius, weights, squared, symmetric_bound, return_stats
        As in :func:`robomem.shapes.metrics.dtw_neighbors`.
    client : distributed.Client
        The cluster to run on.
    blocks : int, optional
        Blocks of rows (tasks); by default :data:`BLOCKS_PER_THREAD` for each worker
        thread, at most one a row.
    threads_per_task : int
        Threads each task runs the cascade on (1: one task a worker thread).
    on_block : callable, optional
        Called as ``on_block(done, blocks)`` as each block comes in (a progress bar).

    Returns
    -------
    As :func:`robomem.shapes.metrics.dtw_neighbors`.
    """
    xs = _dataset(X, "X")
    radius_eps = _eps(eps)
    cluster: Any = client  # distributed's API is untyped
    options = _graph_options(
        xs, sakoe_chiba_radius, weights, squared, threads_per_task, symmetric_bound
    )
    n = len(xs)
    ranges = row_blocks(n, min(_blocks(cluster, blocks), n))
    results = _run_blocks(cluster, xs, _neighbor_rows, ranges, (radius_eps, options), on_block)
    rows_i, cols, dists = [], [], []
    counts: dict[str, int] = {}
    for (lo, hi), (indptr, indices, distances, block_counts) in zip(ranges, results, strict=True):
        rows_i.append(np.repeat(np.arange(lo, hi, dtype=np.int64), np.diff(indptr)))
        cols.append(indices)
        dists.append(distances)
        for key, value in block_counts.items():
            counts[key] = counts.get(key, 0) + int(value)
    graph = _symmetric(n, rows_i, cols, dists)
    if return_stats:
        return graph, PruningStats(**counts)
    return graph


def _symmetric(
    n: int,
    rows_i: list[npt.NDArray[np.int64]],
    cols: list[npt.NDArray[np.int64]],
    dists: list[npt.NDArray[np.float64]],
) -> csr_matrix:
    """The graph's CSR form from its pairs ``i < j``: each pair in both rows, the
    diagonal as 0, columns sorted within each row (as the local run builds it)."""
    upper_i = np.concatenate([*rows_i, np.zeros(0, dtype=np.int64)])
    upper_j = np.concatenate([*cols, np.zeros(0, dtype=np.int64)])
    upper_d = np.concatenate([*dists, np.zeros(0)])
    diagonal = np.arange(n, dtype=np.int64)
    r = np.concatenate([upper_i, upper_j, diagonal])
    c = np.concatenate([upper_j, upper_i, diagonal])
    d = np.concatenate([upper_d, upper_d, np.zeros(n)])
    canonical = coo_matrix((d, (r, c)), shape=(n, n)).tocsr()
    canonical.sort_indices()
    return csr_matrix(
        (canonical.data, canonical.indices.astype(np.int64), canonical.indptr.astype(np.int64)),
        shape=(n, n),
    )
