r"""Exact dynamic time warping (DTW) of multivariate series, and range queries under it.

Definition
----------
For series :math:`a` of shape ``(n, d)`` and :math:`b` of shape ``(m, d)``, the local
cost of aligning point :math:`i` of :math:`a` with point :math:`j` of :math:`b` is the
weighted squared Euclidean distance

.. math:: c(i, j) = \sum_{k=1}^{d} w_k \, (a_{ik} - b_{jk})^2

(all :math:`w_k = 1` unless ``weights`` is given). A warping path runs from
:math:`(0, 0)` to :math:`(n-1, m-1)` in steps of :math:`(1, 0)`, :math:`(0, 1)` or
:math:`(1, 1)`; the accumulated cost :math:`D(n-1, m-1)` is the least sum of :math:`c`
along a path, by :math:`D(i, j) = c(i, j) + \min(D(i-1, j), D(i, j-1), D(i-1, j-1))`.
The DTW distance is :math:`\sqrt{D(n-1, m-1)}`, as in tslearn; ``squared=True`` returns
:math:`D(n-1, m-1)` itself.

With ``sakoe_chiba_radius=r`` only cells near the diagonal may be used, widened by the
length difference for unequal lengths (tslearn's ``sakoe_chiba_mask``): for
:math:`n \le m`, row :math:`i` may use columns :math:`\max(0, i-r) .. \min(m-1, i+(m-n)+r)`,
and symmetrically for :math:`n > m`. See ``docs/dtw.md``.

Inputs
------
A series is an array-like of shape ``(n_points, d)``, or ``(n_points,)`` for ``d = 1``,
or a :class:`robomem.model.Trajectory` (its ``positions``, ``d = 3``). A collection of
series is a sequence of them (lengths may differ), or an array of shape
``(n_series, n_points, d)``, or of shape ``(n_series, n_points)`` for ``d = 1``. Values
must be finite; all series of a call must have the same ``d``.

The kernels are in Rust (``robomem._core``) and release the GIL; ``cdist_dtw`` and
``dtw_neighbors`` run on ``n_jobs`` threads (``None`` or ``-1``: one per core).

Precision
---------
Everything is exact float64 unless ``cdist_dtw(..., precision="f32")`` is asked for:
then the lane kernels run in single precision (16 pairs per AVX-512 register, 8 per
AVX2 one), each input value rounded to float32 once and the whole recurrence, the
accumulation included, in float32. The error of a squared cost ``D`` of series of
lengths ``n`` and ``m`` in ``d`` dimensions is bounded a priori, with ``u = 2**-24``,
``γ = k·u / (1 − k·u)`` for ``k = n + m + d + 2``, ``S`` the largest absolute coordinate
of the two series, ``W`` the sum of the weights (``d`` without) and
``E = 2·u·S·sqrt(W·(n + m − 1))``:

.. math:: |D_{f32} - D| \le \gamma D + (1 + \gamma) E (2 \sqrt{D} + E)

(no value above 3.4e38, none subnormal; derivation in ``robomem_core::dtw_lanes``).
The first term is relative; the second comes from rounding the inputs and grows with
``S``, so series far from the origin (coordinates of 1e3 moving by 1) lose the most.
The distance ``sqrt(D)`` moves by at most ``min(sqrt(B), B / sqrt(D))`` for a bound
``B`` of the cost. Observed errors are typically about 100 times below the bound.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, TypeAlias, overload

import numpy as np
import numpy.typing as npt
from scipy.sparse import csr_matrix

from robomem import _core
from robomem.errors import UsageError
from robomem.model import Trajectory

__all__ = ["PruningStats", "cdist_dtw", "dtw", "dtw_neighbors", "dtw_path"]

FloatArray: TypeAlias = npt.NDArray[np.float64]
SeriesLike: TypeAlias = npt.ArrayLike | Trajectory
"""One series: ``(n_points, d)``, ``(n_points,)``, or a Trajectory."""
DatasetLike: TypeAlias = Sequence[SeriesLike] | FloatArray
"""Several series: a sequence of series, or an array ``(n_series, n_points[, d])``."""


@dataclass(frozen=True, slots=True)
class PruningStats:
    """How many pairs each stage of the :func:`dtw_neighbors` cascade settled.

    Every pair ``i < j`` is counted once, by the first stage that settled it; the
    counts add up to ``pairs``.

    Attributes
    ----------
    pairs : int
        Pairs ``i < j`` examined, ``n (n - 1) / 2``.
    kim : int
        Discarded by LB_Kim (first and last points).
    envelope : int
        Discarded by the envelope bound ``LB(a, b)``.
    envelope_reverse : int
        Discarded by the reverse envelope bound ``LB(b, a)``, or by LB_Improved
        (Lemire 2009) after it.
    abandoned : int
        DTW started and abandoned early.
    rejected : int
        DTW computed in full, above ``eps``.
    accepted : int
        DTW computed in full, within ``eps``: the edges ``i < j`` of the graph.
    """

    pairs: int
    kim: int
    envelope: int
    envelope_reverse: int
    abandoned: int
    rejected: int
    accepted: int

    @property
    def pruned(self) -> int:
        """Pairs settled without a full DTW computation."""
        return self.kim + self.envelope + self.envelope_reverse + self.abandoned


# --- validation -------------------------------------------------------------------------


def _series(x: SeriesLike, name: str) -> FloatArray:
    if isinstance(x, Trajectory):
        x = x.positions
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"{name}: not an array of numbers ({exc})") from None
    if arr.ndim == 1:
        arr = arr[:, np.newaxis]
    if arr.ndim != 2:
        raise UsageError(f"{name}: expected shape (n_points, d) or (n_points,), got {arr.shape}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise UsageError(f"{name}: empty series, shape {arr.shape}")
    finite = np.isfinite(arr)
    if not finite.all():
        point = int(np.argmin(finite.all(axis=1)))
        raise UsageError(f"{name}: non-finite value at point {point}: {arr[point].tolist()}")
    # C order and aligned, as the core reads it (a view into a byte buffer at an odd
    # offset, as np.frombuffer or a deserialiser may make, is copied once here)
    return np.require(arr, dtype=np.float64, requirements=["C", "A"])


def _dataset(xs: DatasetLike, name: str) -> list[FloatArray]:
    if isinstance(xs, np.ndarray) and xs.dtype != object:
        if xs.ndim == 2:
            xs = xs[:, :, np.newaxis]
        if xs.ndim != 3:
            raise UsageError(
                f"{name}: expected an array of shape (n_series, n_points[, d]), got {xs.shape}"
            )
    elif isinstance(xs, str | bytes) or not isinstance(xs, Sequence | np.ndarray):
        raise UsageError(f"{name}: expected a sequence of series, got {type(xs).__name__}")
    series = [_series(s, f"{name}[{i}]") for i, s in enumerate(xs)]
    if not series:
        raise UsageError(f"{name}: no series given")
    d = series[0].shape[1]
    for i, s in enumerate(series):
        if s.shape[1] != d:
            raise UsageError(f"{name}[{i}]: {s.shape[1]} dimensions, but {name}[0] has {d}")
    return series


def _radius(radius: int | None) -> int | None:
    if radius is None:
        return None
    if isinstance(radius, bool) or not isinstance(radius, numbers.Integral) or radius < 0:
        raise UsageError(f"sakoe_chiba_radius must be None or an int >= 0, not {radius!r}")
    return int(radius)


def _weights(weights: npt.ArrayLike | None, d: int) -> list[float] | None:
    if weights is None:
        return None
    try:
        w = np.asarray(weights, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"weights: not an array of numbers ({exc})") from None
    if w.shape != (d,):
        raise UsageError(f"weights: expected shape ({d},), one per dimension, got {w.shape}")
    bad = ~(np.isfinite(w) & (w >= 0))
    if bad.any():
        k = int(np.argmax(bad))
        raise UsageError(f"weights[{k}]: must be finite and >= 0, not {w[k]}")
    return [float(v) for v in w]


def _eps(eps: float) -> float:
    try:
        value = float(eps)
    except (TypeError, ValueError):
        raise UsageError(f"eps must be a number >= 0, not {eps!r}") from None
    if not value >= 0:
        raise UsageError(f"eps must be a number >= 0, not {eps!r}")
    return value


def _graph_options(
    xs: list[FloatArray],
    sakoe_chiba_radius: int | None,
    weights: npt.ArrayLike | None,
    squared: bool,
    n_jobs: int | None,
    symmetric_bound: bool,
) -> dict[str, Any]:
    """The core's keywords of the ε-graph kernels, checked (:func:`dtw_neighbors`)."""
    return {
        "band": _radius(sakoe_chiba_radius),
        "weights": _weights(weights, xs[0].shape[1]),
        "squared": bool(squared),
        "threads": _threads(n_jobs),
        "symmetric": bool(symmetric_bound),
    }


PRECISIONS = ("f64", "f32")
"""The accepted values of ``cdist_dtw``'s ``precision``."""


def _precision(precision: str) -> str:
    if not isinstance(precision, str) or precision not in PRECISIONS:
        raise UsageError(f"precision must be 'f64' or 'f32', not {precision!r}")
    return precision


def _threads(n_jobs: int | None) -> int:
    if n_jobs is None or (not isinstance(n_jobs, bool) and n_jobs == -1):
        return 0
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, numbers.Integral) or n_jobs < 1:
        raise UsageError(f"n_jobs must be None, -1 or an int >= 1, not {n_jobs!r}")
    return int(n_jobs)


def _pair(
    x: SeriesLike, y: SeriesLike, radius: int | None, weights: npt.ArrayLike | None
) -> tuple[FloatArray, FloatArray, int | None, list[float] | None]:
    a, b = _series(x, "x"), _series(y, "y")
    if a.shape[1] != b.shape[1]:
        raise UsageError(f"x has {a.shape[1]} dimensions but y has {b.shape[1]}")
    return a, b, _radius(radius), _weights(weights, a.shape[1])


# --- the triad --------------------------------------------------------------------------


def dtw(
    x: SeriesLike,
    y: SeriesLike,
    *,
    sakoe_chiba_radius: int | None = None,
    weights: npt.ArrayLike | None = None,
    squared: bool = False,
) -> float:
    """The DTW distance of two series.

    Parameters
    ----------
    x : array_like of shape (n, d) or (n,), or Trajectory
        The first series.
    y : array_like of shape (m, d) or (m,), or Trajectory
        The second series; lengths may differ, ``d`` may not.
    sakoe_chiba_radius : int, optional
        The band radius (widened by ``|n - m|``, as tslearn does); no band if None.
    weights : array_like of shape (d,), optional
        Non-negative weights of the dimensions in the squared local cost.
    squared : bool, default False
        Return the accumulated squared cost instead of its square root.

    Returns
    -------
    float
        ``sqrt(D(n - 1, m - 1))``, or ``D(n - 1, m - 1)`` with ``squared``.

    Raises
    ------
    UsageError
        For an empty or non-finite series, mismatched dimensions, bad weights or
        radius.

    Examples
    --------
    >>> from robomem.shapes.metrics import dtw
    >>> dtw([0.0, 1.0, 2.0], [0.0, 2.0])
    1.0
    >>> dtw([[0, 0, 0], [1, 1, 1]], [[0, 0, 0], [0, 0, 0], [1, 1, 3]], squared=True)
    4.0
    """
    a, b, radius, w = _pair(x, y, sakoe_chiba_radius, weights)
    return _core.dtw_distance(a, b, band=radius, weights=w, squared=squared)


def dtw_path(
    x: SeriesLike,
    y: SeriesLike,
    *,
    sakoe_chiba_radius: int | None = None,
    weights: npt.ArrayLike | None = None,
    squared: bool = False,
) -> tuple[list[tuple[int, int]], float]:
    """An optimal warping path of two series, and their DTW distance.

    The accumulated costs of the band are kept, then the path is traced back from
    ``(n - 1, m - 1)``, stepping to the predecessor of least accumulated cost; ties go
    to the diagonal ``(i - 1, j - 1)``, then ``(i - 1, j)``, then ``(i, j - 1)`` (the
    rule of tslearn's ``dtw_path``). Memory is ``O(n × band width)``.

    Parameters
    ----------
    x : array_like of shape (n, d) or (n,), or Trajectory
        The first series.
    y : array_like of shape (m, d) or (m,), or Trajectory
        The second series.
    sakoe_chiba_radius : int, optional
        As in :func:`dtw`.
    weights : array_like of shape (d,), optional
        As in :func:`dtw`.
    squared : bool, default False
        As in :func:`dtw`.

    Returns
    -------
    path : list of (int, int)
        The aligned index pairs ``(i, j)``, from ``(0, 0)`` to ``(n - 1, m - 1)``, each
        step ``(1, 0)``, ``(0, 1)`` or ``(1, 1)``.
    distance : float
        The same value as :func:`dtw`; the local costs along ``path`` sum to its square
        (or to it, with ``squared``).

    Examples
    --------
    >>> from robomem.shapes.metrics import dtw_path
    >>> path, distance = dtw_path([1.0, 2.0, 3.0], [1.0, 2.0, 2.0, 3.0])
    >>> path
    [(0, 0), (1, 1), (1, 2), (2, 3)]
    >>> distance
    0.0
    """
    a, b, radius, w = _pair(x, y, sakoe_chiba_radius, weights)
    return _core.dtw_path(a, b, band=radius, weights=w, squared=squared)


def cdist_dtw(
    X: DatasetLike,  # noqa: N803 (the name scikit-learn and tslearn use)
    Y: DatasetLike | None = None,  # noqa: N803
    *,
    sakoe_chiba_radius: int | None = None,
    weights: npt.ArrayLike | None = None,
    squared: bool = False,
    n_jobs: int | None = None,
    precision: Literal["f64", "f32"] = "f64",
) -> FloatArray:
    """The matrix of DTW distances between two collections of series.

    Parameters
    ----------
    X : sequence of array_like of shape (n_i, d), or ndarray of shape (n, len, d)
        The first collection (see the module docs for the accepted forms).
    Y : same as X, optional
        The second collection; ``X`` against itself if None (then only the pairs
        ``i < j`` are computed: the result is symmetric with a zero diagonal).
    sakoe_chiba_radius : int, optional
        As in :func:`dtw`.
    weights : array_like of shape (d,), optional
        As in :func:`dtw`.
    squared : bool, default False
        As in :func:`dtw`.
    n_jobs : int, optional
        Threads; None or -1 for one per core.
    precision : {"f64", "f32"}, default "f64"
        ``"f64"``: exact, equal to :func:`dtw` bit for bit. ``"f32"``: the
        single-precision lane kernels, about twice the cells per second on AVX-512 and
        AVX2, within the a-priori bound of the module docs (section *Precision*) of the
        exact value: for a squared cost ``D`` of series of lengths ``n`` and ``m``,
        ``|D_f32 − D| ≤ γ·D + (1 + γ)·E·(2·sqrt(D) + E)`` with ``u = 2**-24``,
        ``γ = k·u / (1 − k·u)``, ``k = n + m + d + 2``, ``E = 2·u·S·sqrt(W·(n + m − 1))``,
        ``S`` the largest absolute coordinate of the two series and ``W`` the sum of the
        weights (``d`` without). The result is float64 either way.

    Returns
    -------
    ndarray of shape (n, m)
        ``dtw(X[i], Y[j])`` at ``[i, j]``; ``m = n`` when ``Y`` is None.

    Raises
    ------
    UsageError
        For bad series, weights, radius or ``n_jobs``, an unknown ``precision``, and
        with ``precision="f32"`` a value beyond float32's range (``|v| > 3.4e38``) or a
        cost that overflows it (an error rather than an infinite distance).

    Examples
    --------
    >>> from robomem.shapes.metrics import cdist_dtw
    >>> cdist_dtw([[0.0, 1.0, 2.0], [0.0, 2.0], [5.0]], squared=True)
    array([[ 0.,  1., 50.],
           [ 1.,  0., 34.],
           [50., 34.,  0.]])
    """
    xs = _dataset(X, "X")
    ys = None if Y is None else _dataset(Y, "Y")
    d = xs[0].shape[1]
    if ys is not None and ys[0].shape[1] != d:
        raise UsageError(f"X has {d} dimensions but Y has {ys[0].shape[1]}")
    return _core.cdist_dtw(
        xs,
        ys,
        band=_radius(sakoe_chiba_radius),
        weights=_weights(weights, d),
        squared=squared,
        threads=_threads(n_jobs),
        precision=_precision(precision),
    )


@overload
def dtw_neighbors(
    X: DatasetLike,  # noqa: N803
    eps: float,
    *,
    sakoe_chiba_radius: int | None = ...,
    weights: npt.ArrayLike | None = ...,
    squared: bool = ...,
    n_jobs: int | None = ...,
    symmetric_bound: bool = ...,
    return_stats: Literal[False] = ...,
) -> csr_matrix: ...
@overload
def dtw_neighbors(
    X: DatasetLike,  # noqa: N803
    eps: float,
    *,
    sakoe_chiba_radius: int | None = ...,
    weights: npt.ArrayLike | None = ...,
    squared: bool = ...,
    n_jobs: int | None = ...,
    symmetric_bound: bool = ...,
    return_stats: Literal[True],
) -> tuple[csr_matrix, PruningStats]: ...
def dtw_neighbors(
    X: DatasetLike,  # noqa: N803
    eps: float,
    *,
    sakoe_chiba_radius: int | None = None,
    weights: npt.ArrayLike | None = None,
    squared: bool = False,
    n_jobs: int | None = None,
    symmetric_bound: bool = True,
    return_stats: bool = False,
) -> csr_matrix | tuple[csr_matrix, PruningStats]:
    """The ε-graph: every pair of series at DTW distance ``<= eps``, as a sparse matrix.

    Exact, and equal to ``cdist_dtw(X) <= eps`` edge for edge, but most pairs are
    discarded by lower bounds before any DTW is computed: LB_Kim on the first and last
    points, then envelope bounds (LB_Keogh for several dimensions and unequal lengths,
    coarse ones on blocks of points first), optionally the reverse ones and
    LB_Improved, then DTW abandoned as soon as its cost must exceed ``eps``, swept from
    the end where the two series differ more. A pair swept from its end has the same
    cost summed in the other order, so its distance may differ from :func:`dtw`'s in the
    last few units of the last place (at most ``4·(n + m)`` ulps relative); a pair that
    close to ``eps`` is swept forward again, so the edges are exact. No ``n × n`` dense
    matrix is ever held. See ``docs/dtw.md``.

    Parameters
    ----------
    X : sequence of array_like of shape (n_i, d), or ndarray of shape (n, len, d)
        The series (see the module docs for the accepted forms).
    eps : float
        The radius, in the units of the distance (squared ones with ``squared``);
        inclusive.
    sakoe_chiba_radius : int, optional
        As in :func:`dtw`.
    weights : array_like of shape (d,), optional
        As in :func:`dtw`.
    squared : bool, default False
        As in :func:`dtw`; ``eps`` and the stored values are then squared costs.
    n_jobs : int, optional
        Threads; None or -1 for one per core.
    symmetric_bound : bool, default True
        Also try the reverse envelope bound ``LB(b, a)`` before DTW.
    return_stats : bool, default False
        Also return how many pairs each stage pruned.

    Returns
    -------
    graph : scipy.sparse.csr_matrix of shape (n, n)
        Symmetric; ``graph[i, j]`` is the distance of each pair within ``eps``, the
        diagonal stored explicitly as 0 (as are the zero distances of identical series),
        column indices sorted in each row.
    stats : PruningStats
        Only with ``return_stats``.

    Examples
    --------
    >>> from robomem.shapes.metrics import dtw_neighbors
    >>> g, stats = dtw_neighbors([[0.0, 1.0, 2.0], [0.0, 1.0, 2.5], [5.0, 5.0]], 1.0,
    ...                          return_stats=True)
    >>> g.toarray()
    array([[0. , 0.5, 0. ],
           [0.5, 0. , 0. ],
           [0. , 0. , 0. ]])
    >>> g.nnz, stats.pairs, stats.accepted, stats.pruned
    (5, 3, 1, 2)
    """
    xs = _dataset(X, "X")
    radius_eps = _eps(eps)
    indptr, indices, data, counts = _core.dtw_neighbors(
        xs,
        radius_eps,
        **_graph_options(xs, sakoe_chiba_radius, weights, squared, n_jobs, symmetric_bound),
    )
    n = len(xs)
    graph = csr_matrix((data, indices, indptr), shape=(n, n))
    if return_stats:
        return graph, PruningStats(**counts)
    return graph
